"""SOAP with vectorised geometry (`--planner soap_fast`): the faithful planner's decisions, faster.

The search, its nodes, costs and order are `SoapPlanner`'s; three things are computed once
instead of many times, or in numpy instead of Python:

- a node's predicted view: within one search, nodes reached by different paths often share a
  pose and time (p, l, t), and so share what they see; the lane points' hidden flags of each
  (p, l, t), exactly equal as floats, are computed once, for all tracks in one call;
- the tracked cars' boxes and the occluding edges, once per node time;
- the safety check of a node's children, all at once (`soap_batch.is_safe`).

The shadows themselves are stepped per node as in the faithful planner (they depend on the
parent's shadows). `tests/core/test_soap_fast.py` checks that both plan the same trajectories.
"""

from __future__ import annotations

import numpy as np

from padai.planners import soap_batch
from padai.planners.soap import _Node, SoapPlanner
from padai.planners.soap_game import Snapshot, Tracked
from padai.perception.shadows import scan_shadows, ShadowState, window


class SoapFastPlanner(SoapPlanner):
    name = 'soap_fast'

    def _search(self, root: _Node, snap: Snapshot, shadows: ShadowState, tracked: Tracked
                ) -> list[_Node] | None:
        # Valid within one search: the tracked cars are those of this observation.
        self._scans: dict[tuple[float, float, float], list] = {}
        self._occ: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        return super()._search(root, snap, shadows, tracked)

    def _occluders(self, tracked: Tracked, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        hit = self._occ.get(t_s)
        if hit is None:
            hit = self._occ[t_s] = super()._occluders(tracked, t_s)
        return hit

    def _predict(self, state: ShadowState, node: _Node, tracked: Tracked) -> ShadowState:
        tracks, sp = self.world.tracks, self.p.shadow
        key = (node.p, node.l, node.t)
        scans = self._scans.get(key)
        if scans is None:
            # The visibility test is point by point: one call over every track's window.
            windows = [window(track, node.p, sp) for track in tracks]
            xy = np.concatenate([t.xy[i0:i1] for t, (i0, i1) in zip(tracks, windows)])
            hidden = self._node_view(node, tracked)(xy)
            cuts = np.cumsum([i1 - i0 for i0, i1 in windows])[:-1]
            scans = self._scans[key] = [(i0, i1, h) for (i0, i1), h in
                                        zip(windows, np.split(hidden, cuts))]
        return scan_shadows(tracks, state, node.t, scans, self.world.hidden, sp)

    def _safe_children(self, n: _Node, view: Snapshot) -> list[_Node]:
        # `_children` for all lateral moves and progress steps at once, same arithmetic.
        p, dt = self.p, self.p.step_s
        moves = list(self._moves(n))
        if not moves:
            return []
        dl, l_new, a_lat, j_lo, j_hi = (np.array(x) for x in zip(*moves))  # [K] each
        count = np.maximum(j_hi - j_lo + 1, 0)
        move = np.repeat(np.arange(len(moves)), count)  # [C] each child's move
        j = np.arange(len(move)) - np.repeat(np.cumsum(count) - count - j_lo, count)
        dl, l_m, a_lat = dl[move], l_new[move], a_lat[move]
        dp = j * p.grid_p_m
        a = 2.0 * (dp - n.v * dt) / (dt * dt)
        v = n.v + a * dt
        keep = ~((np.abs(dl) > 3.0 * dp + 1e-9) | (v < -1e-9)
                 | (v > self.ego_dyn.v_max_mps + 1e-9))
        v = np.maximum(v, 0.0)
        # Our ego must also follow it: lateral accel within the curvature limit.
        kappa = self.scenario.ego.limits.curvature_max_1pm
        keep &= ~((dl != 0.0) & (a_lat > kappa * soap_batch._pow2(np.minimum(n.v, v))))
        l_m, dl, a, v, s_m = l_m[keep], dl[keep], a[keep], v[keep], n.p + dp[keep]
        t_s = n.t + dt
        ok = soap_batch.is_safe(self.world, view, s_m, l_m, v, t_s)
        return [_Node(s, ln, vn, t_s, an, d) for s, ln, vn, an, d, good in zip(
            s_m.tolist(), l_m.tolist(), v.tolist(), a.tolist(), dl.tolist(), ok.tolist())
            if good]
