"""The `padai` command line: scenarios, render, simulate, eval, report, train, bench, rerun,
stack, ... One subcommand per job; the modules behind them have no command lines of their own."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from padai.config import ConfigError
from padai.tools import rerun_log
from padai.options import defer, field_option, given, seeds_text


def _scenario_and_mode(name: str, mode: str | None):
    from padai.world.scenario import load_scenario

    scenario = load_scenario(name)
    if mode is not None and mode not in scenario.modes:
        raise ConfigError(f'{name}: unknown mode {mode!r} (modes: '
                          f'{", ".join(scenario.mode_names)})')
    return scenario


def cmd_scenarios(args: argparse.Namespace) -> int:
    from padai.world.scenario import list_scenarios, load_scenario

    for name in list_scenarios():
        sc = load_scenario(name)
        print(f'{name}: {sc.description}')
        for mode in sc.modes.values():
            print(f'  {mode.name:<10} {mode.description}')
    print('Benchmark v1 (hidden agents timed at reset), for its recorded results: '
          + ', '.join(f'v1/{name}' for name in list_scenarios()))
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from padai.evaluation.rollout import run_episode
    from padai.planners import make_planner
    from padai.sim.simulator import Simulator
    from padai.tools.render import draw_step

    scenario = _scenario_and_mode(args.scenario, args.mode)
    sim = Simulator(scenario)
    record = run_episode(sim, make_planner(args.planner), args.mode, args.seed,
                         until_s=args.time)
    step = record.steps[-1]
    out = draw_step(sim, step, args.output, title=(
        f'{scenario.name} / {record.mode} / seed {args.seed} / t = {step.t_s:.1f} s'))
    print(f'wrote {out} (t = {step.t_s:.1f} s, {record.outcome.name.lower()})')
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from padai.evaluation.rollout import mean_speed, run_episode
    from padai.planners import make_planner
    from padai.sim.simulator import Simulator

    scenario = _scenario_and_mode(args.scenario, args.mode)
    sim = Simulator(scenario)
    record = run_episode(sim, make_planner(args.planner), args.mode, args.seed)
    print(f'{scenario.name} mode={record.mode} seed={args.seed}: {record.outcome.name.lower()} '
          f'({record.reason}) after {record.steps[-1].t_s:.1f} s, mean speed '
          f'{mean_speed(record):.1f} m/s')
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from padai.evaluation.evaluate import EvalConfig, evaluate, format_summary, write_results

    results = evaluate(EvalConfig(args.scenario, args.planner,
                                  **given(args, 'checkpoint', 'episodes', 'seed', 'workers',
                                          'gate', 'ray', 'address')))
    print(format_summary(results))
    if args.json is not None:
        print(f'wrote {write_results(results, args.json)}')
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from padai.evaluation.reproduce import reproduce

    failed = 0
    for path in args.results:
        c = reproduce(path, args.workers)
        failed += bool(c.differences)
        print(f'{path}: ' + (f'{len(c.differences)} differences' if c.differences
                             else f'the same, {c.episodes} episodes'))
        for line in c.differences[:args.show]:
            print(f'  {line}')
    return 1 if failed else 0


def cmd_report(args: argparse.Namespace) -> int:
    from padai.tools.report import make_report

    for path in make_report(args.results, args.out, figures=args.figures,
                            trigger_figures=args.trigger_figures, runs=args.runs):
        print(f'wrote {path}')
    return 0


def cmd_ablate(args: argparse.Namespace) -> int:
    from padai.learning.ablate import command_line

    return command_line(args)


def cmd_train(args: argparse.Namespace) -> int:
    from padai.learning.train import run

    return run(args)


def cmd_teacher(args: argparse.Namespace) -> int:
    import json

    from padai.decision.policy_io import EnvConfig
    from padai.learning.teacher import evaluate_teacher

    result = evaluate_teacher(EnvConfig(scenario=args.scenario), args.teacher, args.episodes,
                              args.seed)
    print(json.dumps(result, indent=2))
    return 0


def cmd_collect_prediction_data(args: argparse.Namespace) -> int:
    from padai.learning.prediction_data import collect_dataset, CollectionConfig, parse_seeds
    from padai.learning.predictor_training import command_line
    from padai.prediction.features import PredictionDataConfig

    names = {k: tuple(v.split(',')) for k, v in given(args, 'scenarios', 'planners').items()}
    seeds = {k: parse_seeds(v) for k, v in given(args, 'train_seeds', 'heldout_seeds').items()}
    cfg = CollectionConfig(**names, **seeds,
                           data=PredictionDataConfig(**given(args, step_stride='stride')))
    meta = collect_dataset(args.out, cfg, command_line())
    for split, info in meta['splits'].items():
        print(f'{split}: {info["samples"]} samples from seeds '
              f'{seeds_text(getattr(cfg, split + "_seeds"))} ({info["wall_s"]} s)')
    print(f'wrote {args.out}')
    return 0


def cmd_train_predictor(args: argparse.Namespace) -> int:
    import torch

    from padai.learning.predictor_training import command_line, run_training, TrainConfig

    if args.threads:
        torch.set_num_threads(args.threads)
    run_training(args.data, args.out, TrainConfig(**given(args, 'epochs', 'seed', 'max_samples')),
                 init=args.init, command=command_line(), timing_episodes=args.timing_episodes)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from padai.model.export import export_onnx

    if not args.checkpoint.is_file():
        raise ConfigError(f'{args.checkpoint}: no such checkpoint')
    out = args.output or args.checkpoint.with_suffix('.onnx')
    print(f'wrote {export_onnx(args.checkpoint, out)}')
    return 0


# The parts of `padai bench`, in the order it runs them (padai.tools.bench.run).
BENCH_PARTS = ('sim', 'env', 'planners', 'padai', 'gate', 'ros', 'faults', 'train')


def cmd_distill(args: argparse.Namespace) -> int:
    from padai.learning.distill import distill
    from padai.learning.teacher import PretrainConfig
    from padai.shipped import shipped_policy

    teachers = {}
    for item in args.teacher or ['overtake', 't_intersection', 'crossroad']:
        name, _, path = item.partition('=')
        path = path or shipped_policy(name)
        if path is None or not Path(path).is_file():
            raise ConfigError(f'--teacher {item}: no checkpoint (give SCENARIO=PATH)')
        teachers[name] = Path(path)
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    config = PretrainConfig(**given(args, 'episodes', 'epochs', 'action_noise', 'learning_rate'))
    distill(teachers, config, args.out, seed=args.seed, init=args.init)
    print(f'wrote {args.out}')
    return 0


def cmd_convert_rllib(args: argparse.Namespace) -> int:
    from padai.learning.rllib_engine import convert_checkpoint

    print(f'wrote {convert_checkpoint(args.checkpoint, args.output)}')
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from padai.tools.bench import run

    return run(args)


def cmd_stack_up(args: argparse.Namespace) -> int:
    from padai_ros.stack import up  # imports rclpy: only for this command

    return up(args)


def planner_option(p: argparse.ArgumentParser, checked: bool = False, **kwargs) -> None:
    """--planner, its help listing the registered planners (read when the help is printed);
    `checked`: an unregistered name is a usage error (else `make_planner` refuses it)."""
    def planners() -> str:
        from padai.planners import describe_planners

        return describe_planners()

    def registered(name: str) -> str:
        from padai.planners import registered

        try:
            registered(name)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None
        return name

    default = 'default: %(default)s' if 'default' in kwargs else 'required'
    defer(p.add_argument('--planner', type=registered if checked else None,
                         help=f'a registered planner ({default}): %(planners)s', **kwargs),
          'planners', planners)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='padai', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)
    sub.add_parser('scenarios', help='list the shipped scenarios and their modes').set_defaults(
        fn=cmd_scenarios)

    def episode_args(p: argparse.ArgumentParser) -> None:
        p.add_argument('--scenario', required=True, help='shipped name or path to a YAML file')
        p.add_argument('--mode', default=None, help='mode (default: drawn from the seed)')
        p.add_argument('--seed', type=int, default=0)
        planner_option(p, default='constant_speed')

    p = sub.add_parser('render', help='draw a top-down picture of a scene')
    episode_args(p)
    p.add_argument('--time', type=float, default=0.0, help='simulation time to draw [s]')
    p.add_argument('-o', '--output', type=Path, default=Path('scene.png'))
    p.set_defaults(fn=cmd_render)

    p = sub.add_parser('simulate', help='run one episode and print its outcome')
    episode_args(p)
    p.set_defaults(fn=cmd_simulate)

    p = sub.add_parser('eval', help='closed-loop evaluation of a planner; metrics as JSON')
    p.add_argument('--scenario', required=True, help='shipped name or path to a YAML file')
    planner_option(p, required=True)
    config = 'padai.evaluation.evaluate:EvalConfig'  # where these options' defaults live
    field_option(p, '--checkpoint', owner=f'{config}.checkpoint',
                 help='learned weights, for planners that take them (a planner that needs '
                 'them, padai, gets the shipped policy of the scenario without it)')
    field_option(p, '--episodes', type=int, owner=f'{config}.episodes',
                 help='episodes, modes cycled evenly')
    field_option(p, '--seed', type=int, owner=f'{config}.seed',
                 help='base seed: episode i runs seed + i')
    field_option(p, '--workers', type=int, owner=f'{config}.workers', help='parallel processes')
    p.add_argument('--gate', action='store_const', const=True, default=None,
                   help='run the planner behind the safety gate (RSS on predictions of the '
                   'agents it sees; its plans replaced by the proper response where unsafe)')
    p.add_argument('--ray', action='store_const', const=True, default=None,
                   help='run the --workers as Ray actors, on a local Ray or the cluster of '
                   '--address (the optional extra: make setup EXTRAS=rllib); the same runs as '
                   'a serial evaluation')
    field_option(p, '--address', owner=f'{config}.address',
                 help="with --ray: the Ray cluster to join, 'auto' or ray://HOST:PORT",
                 show=lambda default: 'a local Ray')
    p.add_argument('--json', type=Path, default=None, help='write the results here')
    p.set_defaults(fn=cmd_eval)

    p = sub.add_parser('reproduce', help='re-run recorded eval results and compare them '
                       'episode by episode (exit 1 on any difference)')
    p.add_argument('results', nargs='+', type=Path, help='JSON files written by padai eval')
    p.add_argument('--workers', type=int, default=1, help='parallel processes')
    p.add_argument('--show', type=int, default=10, help='differences listed per file')
    p.set_defaults(fn=cmd_reproduce)

    p = sub.add_parser('report', help='paper-style table and episode figures from eval results')
    p.add_argument('results', nargs='+', type=Path, help='JSON files written by padai eval')
    p.add_argument('-o', '--out', type=Path, default=Path('out/report'))
    p.add_argument('--figures', type=int, default=None, help='figures of the first N episodes '
                   'of each file (default: the first episode of each outcome)')
    p.add_argument('--trigger-figures', action='store_true', help='also, per file, the first '
                   'collision with a hidden agent timed at its trigger (benchmark v2), with the '
                   'visible region at the trigger')
    p.add_argument('--runs', type=int, nargs='*', default=None, metavar='I',
                   help='figures of these episodes (indices) of each file instead (none: no '
                   'episode figures, only --trigger-figures)')
    p.set_defaults(fn=cmd_report)

    p = sub.add_parser('train', help='train the Pad-AI policy with PPO on one scenario')
    from padai.learning.train import add_arguments
    add_arguments(p)
    p.set_defaults(fn=cmd_train)

    p = sub.add_parser('ablate', help="the paper's ablation study: train every variant from "
                       'scratch on a budget, evaluate, table and figures')
    from padai.learning.ablate import add_arguments as ablate_arguments
    ablate_arguments(p)
    p.set_defaults(fn=cmd_ablate)

    p = sub.add_parser('teacher', help='the scripted teacher of `padai train --teacher` alone '
                       "on padai eval's episodes: outcome rates and mean speed as JSON")
    p.add_argument('--scenario', default='overtake', help='shipped name or path to a YAML file')
    p.add_argument('--teacher', default='overtake',
                   help='the teacher (known: overtake, soap; default: overtake)')
    p.add_argument('--episodes', type=int, default=100, help='episodes, modes cycled evenly')
    p.add_argument('--seed', type=int, default=1000, help='base seed: episode i runs seed + i')
    p.set_defaults(fn=cmd_teacher)

    p = sub.add_parser('collect-prediction-data', help='auto-labelled agent histories and '
                       'futures for the learned predictor (train and held-out splits)')
    p.add_argument('--out', type=Path, required=True, help='directory for the split files')
    config = 'padai.learning.prediction_data:CollectionConfig'
    field_option(p, '--train-seeds', owner=f'{config}.train_seeds', show=seeds_text,
                 help="seeds, e.g. '0:45' or '1,2,5'")
    field_option(p, '--heldout-seeds', owner=f'{config}.heldout_seeds', show=seeds_text,
                 help='seeds never trained on')
    field_option(p, '--scenarios', owner=f'{config}.scenarios', help='comma-separated scenarios')
    field_option(p, '--planners', owner=f'{config}.planners',
                 help='ego planners, each runs every episode')
    field_option(p, '--stride', type=int, help='take samples every N steps',
                 owner='padai.prediction.features:PredictionDataConfig.step_stride')
    p.set_defaults(fn=cmd_collect_prediction_data)

    p = sub.add_parser('train-predictor', help='train the learned short-term predictor; '
                       'ADE/FDE on the held-out split beside constant velocity')
    p.add_argument('--data', type=Path, required=True, help='written by '
                   'collect-prediction-data')
    p.add_argument('--out', type=Path, default=Path('models/predictor.pt'))
    config = 'padai.learning.predictor_training:TrainConfig'
    field_option(p, '--epochs', type=int, owner=f'{config}.epochs',
                 help='passes over the training split')
    field_option(p, '--seed', type=int, owner=f'{config}.seed',
                 help='seed of initialisation, shuffling and context dropout')
    p.add_argument('--init', type=Path, default=None, help='fine-tune this checkpoint')
    field_option(p, '--max-samples', type=int, owner=f'{config}.max_samples',
                 help='train on the first N only (0: all)')
    p.add_argument('--threads', type=int, default=0, help='torch threads (0: its default)')
    p.add_argument('--timing-episodes', type=int, default=1, help='episodes a mode to time '
                   'predict calls on (0: skip)')
    p.set_defaults(fn=cmd_train_predictor)

    p = sub.add_parser('export', help="the checkpoint's deterministic policy (normalisation "
                       'included) as ONNX')
    p.add_argument('--checkpoint', type=Path, required=True, help='written by padai train')
    p.add_argument('-o', '--output', type=Path, default=None,
                   help='default: the checkpoint path with suffix .onnx (where the padai '
                   'planner looks)')
    p.set_defaults(fn=cmd_export)

    p = sub.add_parser('distill', help='one student policy for several scenarios, cloned from '
                       "each scenario's teacher policy (padai.learning.distill)")
    p.add_argument('--teacher', action='append', metavar='SCENARIO[=CHECKPOINT]',
                   help='a scenario and its teacher, repeated (default: the three shipped '
                   "scenarios with their shipped policies; a bare name: that scenario's)")
    p.add_argument('--out', type=Path, required=True, help='the student checkpoint to write')
    config = 'padai.learning.teacher:PretrainConfig'  # the cloning settings, as a kick-start's
    field_option(p, '--episodes', type=int, owner=f'{config}.episodes',
                 help='demonstration episodes per scenario')
    field_option(p, '--epochs', type=int, owner=f'{config}.epochs',
                 help='passes over the demonstrations')
    field_option(p, '--action-noise', type=float, owner=f'{config}.action_noise',
                 help='std of the noise on the executed teacher action')
    field_option(p, '--lr', dest='learning_rate', type=float,
                 owner=f'{config}.learning_rate', help='Adam learning rate of the cloning')
    p.add_argument('--seed', type=int, default=1,
                   help='seeds the demonstrations (scenario k: seed + k) and the cloning '
                   '(default: 1)')
    p.add_argument('--init', type=Path, default=None,
                   help='start the student from this checkpoint (default: the first teacher)')
    p.add_argument('--threads', type=int, default=0, help='torch threads (0: its default)')
    p.set_defaults(fn=cmd_distill)

    p = sub.add_parser('convert-rllib', help="an RLlib checkpoint of the Pad-AI policy -> the "
                       "project's policy checkpoint (for padai export, padai eval, the ROS "
                       'planner node)')
    p.add_argument('checkpoint', type=Path, help='a folder written by Algorithm.save_to_path '
                   '(e.g. OUT/rllib of padai train --engine rllib) or its RLModule folder')
    p.add_argument('-o', '--output', type=Path, required=True, help='the .pt file to write')
    p.set_defaults(fn=cmd_convert_rllib)

    p = sub.add_parser('bench', help='simulator, visibility, planner, evaluation and ROS stack '
                       'timings, pinned to one core (make bench)')
    p.add_argument('--episodes', type=int, default=10, help='episodes per mode')
    p.add_argument('--eval-episodes', type=int, default=2,
                   help='episodes per mode for the planner timings')
    p.add_argument('--env-steps', type=int, default=200,
                   help='decisions per scenario of the learning-environment timing')
    p.add_argument('--ros-ticks', type=int, default=1000,
                   help='ticks of the ROS real-time latency run (0: skip it)')
    p.add_argument('--no-faults', dest='faults', action='store_false',
                   help='skip the fault runs of the real-time ROS stack (padai.tools.faults)')
    p.add_argument('--train-steps', type=int, default=3072,
                   help='environment steps of each `padai train` throughput run, on every '
                   'core: the local engine with 2 and 1 torch threads, RLlib with 1 and 2 env '
                   'runners where the optional extra is installed (0: skip them)')
    p.add_argument('--only', nargs='+', choices=BENCH_PARTS, default=None, metavar='PART',
                   help=f'run only these parts, of {", ".join(BENCH_PARTS)} (default: all)')
    p.add_argument('--padai-checkpoint', default=None,
                   help='policy of the padai planner timings (default: the shipped ones)')
    p.set_defaults(fn=cmd_bench)

    p = sub.add_parser('rerun', help='log one episode to Rerun (a viewer or an .rrd file)')
    rerun_log.add_arguments(p)
    p.set_defaults(fn=rerun_log.cmd_rerun)

    p = sub.add_parser('stack', help='the ROS 2 stack: its nodes as processes, episodes')
    stack = p.add_subparsers(dest='stack_command', required=True)
    p = stack.add_parser('up', help='start the nodes of a stack description, run episodes '
                         'through them (results as padai eval), stop them')
    p.add_argument('--scenario', default='crossroad', help='shipped name or path to a YAML file')
    p.add_argument('--mode', default=None, help='run this mode only (default: cycle the modes)')
    p.add_argument('--seed', type=int, default=0, help='base seed: episode i runs seed + i')
    who = p.add_mutually_exclusive_group()
    planner_option(who, checked=True, default='padai')
    who.add_argument('--external-planner', nargs='?', const='external', default=None,
                     metavar='NAME', help="run no planner node: an outside node publishes the "
                     "plans; NAME (default 'external') is the results' planner; the run's "
                     'ROS_DOMAIN_ID is then $ROS_DOMAIN_ID (0 if unset) unless --domain-id')
    p.add_argument('--checkpoint', default=None, help="learned weights (default: the planner's)")
    p.add_argument('--gate', action='store_true', help='run the gate node between the planner '
                   "(the stack's or the outside one) and the sim: the sim follows only what it "
                   'passes on (as padai eval --gate)')
    p.add_argument('--episodes', type=int, default=1, help='episodes, modes cycled evenly')
    step = p.add_mutually_exclusive_group()
    step.add_argument('--lockstep', dest='lockstep', action='store_true', default=True,
                      help='the sim waits for each plan: deterministic (default)')
    step.add_argument('--realtime', dest='lockstep', action='store_false',
                      help='the sim runs on the wall clock')
    p.add_argument('--rerun', nargs='+', default=None, metavar=('spawn|save', 'PATH'),
                   help='run the viz node: a live viewer, or an .rrd file')
    p.add_argument('--record', type=Path, default=None, metavar='DIR',
                   help='run the record node: a bag in DIR')
    p.add_argument('--json', type=Path, default=None, help='write the results here')
    p.add_argument('--profile-ticks', action='store_true',
                   help="also time each message of a step after the step's ego state (sim "
                   'status, visibility, prediction, trajectory: tick_breakdown_ms in the '
                   'results)')
    p.add_argument('--stack', type=Path, default=None, metavar='FILE', help='stack description '
                   '(default: padai_bringup/config/stack.yaml)')
    p.add_argument('--domain-id', type=int, default=None, metavar='N', help='ROS_DOMAIN_ID '
                   '(default: a free one, locked as scripts/with_ros_domain.sh does)')
    p.add_argument('--network', action='store_true', help='DDS on every interface (nodes on '
                   'several hosts); default: the loopback interface only')
    p.set_defaults(fn=cmd_stack_up)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.fn(args)
    except (ConfigError, ValueError) as err:
        print(f'padai {args.command}: error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
