"""What the ego does: quartic/quintic polynomials, semantic motion primitives in the Frenet frame
(`primitives`), trajectories and their feasibility checks, RSS, the safety interaction mechanism
(`safety`) and the mapping between the policy's arrays and primitives (`policy_io`)."""
