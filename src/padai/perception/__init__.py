"""What the ego can see: the visible region by ray casting (`visibility`), the perceived agents
with history and memory (`sensor`), and the policy's observation arrays built from them
(`vectors`: the paper's polylines; `grid`: the occupancy-grid ablation)."""
