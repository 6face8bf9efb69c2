"""Writes the scenario variants (src/padai/world/scenarios/variants/*.yaml) from the shipped
scenario files: each variant is its base file with the changes listed here, so what a variant
changes is written down once (issue 14, robustness beyond the three files; docs/variants.md).

    python scripts/make_variants.py       # rewrites the variant files
"""

from __future__ import annotations

from pathlib import Path

SCENARIOS = Path(__file__).resolve().parents[1] / 'src/padai/world/scenarios'

# variant -> (base scenario, description, [(text in the base file, replacement)])
VARIANTS = {
    'overtake_long_fast_truck': ('overtake', 'a 16 m truck at 6.5-8.5 m/s (12 m, 4-6 in the '
                                 'base)', [
        ('    length_m: 12.0\n', '    length_m: 16.0\n'),
        ('    desired_speed_mps: [4.0, 6.0]\n', '    desired_speed_mps: [6.5, 8.5]\n'),
    ]),
    'overtake_short_sensor': ('overtake', 'a 35 m sensor range (50 m); the oncoming cars '
                              'triggered within 25-35 m', [
        ('  range_m: 50.0\n', '  range_m: 35.0\n'),
        ('trigger_within_m: [35.0, 50.0]', 'trigger_within_m: [25.0, 35.0]'),
    ]),
    't_intersection_close_buildings': ('t_intersection', 'buildings 1.5 m closer to both '
                                       'roads (0.5 m from their edges, 2 m in the base) '
                                       'and side cars at 11-16 m/s (8-15)', [
        ('[[-60.0, -60.0], [-5.5, -60.0], [-5.5, -5.5], [-60.0, -5.5]]',
         '[[-60.0, -60.0], [-4.0, -60.0], [-4.0, -4.0], [-60.0, -4.0]]'),
        ('[[5.5, -60.0], [60.0, -60.0], [60.0, -5.5], [5.5, -5.5]]',
         '[[4.0, -60.0], [60.0, -60.0], [60.0, -4.0], [4.0, -4.0]]'),
        ('        desired_speed_mps: [8.0, 15.0]\n', '        desired_speed_mps: [11.0, 16.0]\n'),
    ]),
    't_intersection_short_sensor': ('t_intersection', 'a 35 m sensor range (80 m)', [
        ('  range_m: 80.0\n', '  range_m: 35.0\n'),
    ]),
    't_intersection_fast_road': ('t_intersection', 'a 16.7 m/s speed limit on the main road '
                                 '(13.9), the ego entering at 12-14 m/s (9-11)', [
        ('    width_m: 3.5\n    speed_limit_mps: 13.9\n  - id: main_w\n',
         '    width_m: 3.5\n    speed_limit_mps: 16.7\n  - id: main_w\n'),
        ('    centerline: [[100.0, 1.75], [-150.0, 1.75]]\n    width_m: 3.5\n'
         '    speed_limit_mps: 13.9\n',
         '    centerline: [[100.0, 1.75], [-150.0, 1.75]]\n    width_m: 3.5\n'
         '    speed_limit_mps: 16.7\n'),
        ('  start_speed_mps: [9.0, 11.0]\n', '  start_speed_mps: [12.0, 14.0]\n'),
    ]),
    'crossroad_fast_cars': ('crossroad', 'crossing cars at 12-18 m/s (8-15) on roads limited '
                            'to 18 m/s (13.9)', [
        ('        desired_speed_mps: [8.0, 15.0]\n', '        desired_speed_mps: [12.0, 18.0]\n'),
        ('    centerline: [[1.75, -120.0], [1.75, 120.0]]\n    width_m: 3.5\n'
         '    speed_limit_mps: 13.9\n',
         '    centerline: [[1.75, -120.0], [1.75, 120.0]]\n    width_m: 3.5\n'
         '    speed_limit_mps: 18.0\n'),
        ('    centerline: [[-1.75, 120.0], [-1.75, -120.0]]\n    width_m: 3.5\n'
         '    speed_limit_mps: 13.9\n',
         '    centerline: [[-1.75, 120.0], [-1.75, -120.0]]\n    width_m: 3.5\n'
         '    speed_limit_mps: 18.0\n'),
    ]),
    'crossroad_short_sensor': ('crossroad', 'a 50 m sensor range (80 m)', [
        ('  range_m: 80.0\n', '  range_m: 50.0\n'),
    ]),
    'crossroad_skewed': ('crossroad', 'a layout of its own: the crossing road 10 m further on '
                         '(x = 10), the corners set back unevenly (the near-side buildings, which '
                         'hide the crossing cars, 1 m from the crossing road, the far-side ones '
                         '8 m; 2 m each in the base), the goal 10 m further, the crossing cars '
                         'at 9-14 m/s', [
        ('[[1.75, -120.0], [1.75, 120.0]]', '[[11.75, -120.0], [11.75, 120.0]]'),
        ('[[-1.75, 120.0], [-1.75, -120.0]]', '[[8.25, 120.0], [8.25, -120.0]]'),
        # buildings: south-west, south-east, north-west, north-east corners
        ('[[-60.0, -60.0], [-5.5, -60.0], [-5.5, -5.5], [-60.0, -5.5]]',
         '[[-60.0, -60.0], [5.5, -60.0], [5.5, -5.5], [-60.0, -5.5]]'),
        ('[[5.5, -60.0], [60.0, -60.0], [60.0, -5.5], [5.5, -5.5]]',
         '[[21.5, -60.0], [70.0, -60.0], [70.0, -5.5], [21.5, -5.5]]'),
        ('[[-60.0, 5.5], [-5.5, 5.5], [-5.5, 60.0], [-60.0, 60.0]]',
         '[[-60.0, 5.5], [5.5, 5.5], [5.5, 60.0], [-60.0, 60.0]]'),
        ('[[5.5, 5.5], [60.0, 5.5], [60.0, 60.0], [5.5, 60.0]]',
         '[[21.5, 5.5], [70.0, 5.5], [70.0, 60.0], [21.5, 60.0]]'),
        ('  goal_s_m: 190.0                 # x = 40\n',
         '  goal_s_m: 200.0                 # x = 50\n'),
        ('        desired_speed_mps: [8.0, 15.0]\n', '        desired_speed_mps: [9.0, 14.0]\n'),
    ]),
}

# Validation variants (variants/validation/): for choosing checkpoints of runs trained across
# sensors, on seeds from 2000, so that no choice is made on the variants above.
VALIDATION = {
    'crossroad_sensor_42': ('crossroad', 'a 42 m sensor range (80 m), for validation', [
        ('  range_m: 80.0\n', '  range_m: 42.0\n'),
    ]),
    't_intersection_sensor_45': ('t_intersection', 'a 45 m sensor range (80 m), for validation', [
        ('  range_m: 80.0\n', '  range_m: 45.0\n'),
    ]),
    't_intersection_sensor_38': ('t_intersection', 'a 38 m sensor range (80 m), for validation', [
        ('  range_m: 80.0\n', '  range_m: 38.0\n'),
    ]),
    'crossroad_closer_faster': ('crossroad', 'buildings 1 m closer to both roads and crossing '
                                'cars at 10-16 m/s (8-15), for validation', [
        ('[[-60.0, -60.0], [-5.5, -60.0], [-5.5, -5.5], [-60.0, -5.5]]',
         '[[-60.0, -60.0], [-4.5, -60.0], [-4.5, -4.5], [-60.0, -4.5]]'),
        ('[[5.5, -60.0], [60.0, -60.0], [60.0, -5.5], [5.5, -5.5]]',
         '[[4.5, -60.0], [60.0, -60.0], [60.0, -4.5], [4.5, -4.5]]'),
        ('[[-60.0, 5.5], [-5.5, 5.5], [-5.5, 60.0], [-60.0, 60.0]]',
         '[[-60.0, 4.5], [-4.5, 4.5], [-4.5, 60.0], [-60.0, 60.0]]'),
        ('[[5.5, 5.5], [60.0, 5.5], [60.0, 60.0], [5.5, 60.0]]',
         '[[4.5, 4.5], [60.0, 4.5], [60.0, 60.0], [4.5, 60.0]]'),
        ('        desired_speed_mps: [8.0, 15.0]\n', '        desired_speed_mps: [10.0, 16.0]\n'),
    ]),
    't_intersection_closer_faster': ('t_intersection', 'buildings 1 m closer to both roads and '
                                     'side cars at 10-16 m/s (8-15), for validation', [
        ('[[-60.0, -60.0], [-5.5, -60.0], [-5.5, -5.5], [-60.0, -5.5]]',
         '[[-60.0, -60.0], [-4.5, -60.0], [-4.5, -4.5], [-60.0, -4.5]]'),
        ('[[5.5, -60.0], [60.0, -60.0], [60.0, -5.5], [5.5, -5.5]]',
         '[[4.5, -60.0], [60.0, -60.0], [60.0, -4.5], [4.5, -4.5]]'),
        ('        desired_speed_mps: [8.0, 15.0]\n', '        desired_speed_mps: [10.0, 16.0]\n'),
    ]),
}

# Variants to train on (variants/training/), never used for validation or tests: domain
# randomisation around the base file, on the near side of the validation variants (buildings
# 1 m closer) and the test variants (1.5 m closer), so that those stay unseen.
TRAINING = {
    't_intersection_closer_05': ('t_intersection', 'buildings 0.5 m closer to both roads and '
                                 'side cars at 9-16 m/s (8-15), for training', [
        ('[[-60.0, -60.0], [-5.5, -60.0], [-5.5, -5.5], [-60.0, -5.5]]',
         '[[-60.0, -60.0], [-5.0, -60.0], [-5.0, -5.0], [-60.0, -5.0]]'),
        ('[[5.5, -60.0], [60.0, -60.0], [60.0, -5.5], [5.5, -5.5]]',
         '[[5.0, -60.0], [60.0, -60.0], [60.0, -5.0], [5.0, -5.0]]'),
        ('        desired_speed_mps: [8.0, 15.0]\n', '        desired_speed_mps: [9.0, 16.0]\n'),
    ]),
    't_intersection_faster_side': ('t_intersection', 'side cars at 10-16 m/s (8-15), for '
                                   'training', [
        ('        desired_speed_mps: [8.0, 15.0]\n', '        desired_speed_mps: [10.0, 16.0]\n'),
    ]),
}

FOLDERS = {**dict.fromkeys(VARIANTS, ''), **dict.fromkeys(VALIDATION, 'validation'),
           **dict.fromkeys(TRAINING, 'training')}


def variant_text(name: str) -> str:
    base, what, changes = {**VARIANTS, **VALIDATION, **TRAINING}[name]
    text = (SCENARIOS / f'{base}.yaml').read_text()
    for old, new in changes:
        if old not in text:
            raise SystemExit(f'{name}: {old!r} is not in {base}.yaml')
        text = text.replace(old, new)
    use = ('a training variant: validation and tests never use it' if name in TRAINING else
           'training never sees it')
    head = f'# Variant of {base}.yaml (scripts/make_variants.py writes it; {use}): {what}.\n'
    return head + text.replace(f'name: {base}\n', f'name: {name}\n', 1)


def main() -> None:
    out = SCENARIOS / 'variants'
    out.mkdir(exist_ok=True)
    for name, folder in FOLDERS.items():
        (out / folder).mkdir(exist_ok=True)
        path = out / folder / f'{name}.yaml'
        path.write_text(variant_text(name))
        print(f'wrote {path}')


if __name__ == '__main__':
    main()
