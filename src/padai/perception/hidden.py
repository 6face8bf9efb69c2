"""Where a hidden vehicle could come from: the routes that cross the ego route, and the point of
each, upstream of the crossing, nearest to it that the ego cannot see.

    routes = crossing_routes(road)                      # once per road
    s = first_hidden_s(routes[0], shapely.Polygon(obs.visible_region))

RSA's phantom vehicles stand there (`padai.planners.rsa`), and the safety mechanism's
phantoms, where it is asked for them (`SafetyConfig.phantom_speed_factor`); SOAP's shadow
tracks are built over the same lane chains (`lane_chains`, `padai.perception.shadows`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from padai.world.road import Polyline, RoadMap
from padai.world.traffic import route_crossing


@dataclass(frozen=True)
class CrossingRoute:
    """A route through the map that crosses the ego route: its polyline and where they meet."""

    lane_ids: tuple[str, ...]
    path: Polyline
    s_other_m: float  # the crossing's arc length along this route [m]
    s_ego_m: float  # the crossing's arc length along the ego route [m]
    half_width_m: float  # half the width of this route's first lane [m]
    speed_limit_mps: float  # the speed limit of its first lane [m/s]
    samples_s: np.ndarray  # [K] arc lengths from the crossing upstream, nearest first [m]
    samples_xy: np.ndarray  # [K, 2] their positions [m]


def lane_chains(road: RoadMap) -> list[list[str]]:
    """Every route through the map: chains of successors from the lanes nobody leads into."""
    targets = {s for lane in road.lanes.values() for s in lane.successors}
    chains = []

    def walk(chain):
        succ = road.lanes[chain[-1]].successors
        if not succ:
            chains.append(chain)
        for nxt in succ:
            if nxt not in chain:
                walk(chain + [nxt])
    for lane_id in road.lanes:
        if lane_id not in targets:
            walk([lane_id])
    return chains


def crossing_routes(road: RoadMap, sample_step_m: float = 1.0) -> tuple[CrossingRoute, ...]:
    """The routes (`lane_chains`) that cross the ego route, other than the ego route itself,
    each sampled every `sample_step_m` from its crossing back to its start."""
    routes = []
    for chain in lane_chains(road):
        if chain == list(road.ego_route):
            continue
        path = road.route(chain)
        cross = route_crossing(path, road.route_path)
        if cross is None:
            continue
        lane = road.lanes[chain[0]]
        s_up = np.arange(cross[0], -1e-9, -sample_step_m)
        routes.append(CrossingRoute(tuple(chain), path, cross[0], cross[1], 0.5 * lane.width_m,
                                    lane.speed_limit_mps, s_up, path.position(s_up)))
    return tuple(routes)


def first_hidden_s(route: CrossingRoute, region: shapely.Polygon) -> float | None:
    """Arc length along `route` of its sample nearest to the crossing (upstream) that lies
    outside the visible region, or None when every sample is visible."""
    seen = shapely.contains_xy(region, route.samples_xy[:, 0], route.samples_xy[:, 1])
    hidden = np.flatnonzero(~seen)
    return float(route.samples_s[hidden[0]]) if len(hidden) else None
