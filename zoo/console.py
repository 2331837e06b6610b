"""The `options-rl` console script: `options-rl COMMAND ARGS...` runs `python -m options_rl.zoo.COMMAND ARGS...`.

    options-rl train selector --skills LIB -f logs
    options-rl report logs/selector --out docs/results
    options-rl --help

Each command keeps its own flags (`options-rl train --help`). A checkout also runs them as
`python -m options_rl.zoo.COMMAND`. The commands need the zoo extra (`pip install 'options-rl[zoo]'`).
"""

from __future__ import annotations

import importlib.util
import runpy
import sys

# command -> (module under options_rl.zoo, what it does)
COMMANDS: dict[str, tuple[str, str]] = {
    "train": ("train", "train skills, selectors or the CCEA baseline (one seed, several, or --vectorize)"),
    "enjoy": ("enjoy", "roll out a trained team greedily, log it to rerun and draw its paths"),
    "explain": ("explain", "decision boundaries of a trained team"),
    "diagnose": ("diagnose", "where a trained rover team stops in the sequence, on its test starts"),
    "experiment": ("experiment", "the thesis experiment: skills, selectors and CCEA over seeds"),
    "report": ("report", "tables and figures from finished runs, on the held-out test starts"),
    "optimize": ("optimize", "hyperparameter search with Optuna"),
    "bench": ("bench", "speed benchmarks that print figures"),
    "baselines": ("baselines", "random choice, fixed assignments and scripted teams, as run folders for the report"),
    "ablation": ("ablation", "selector ablations over seeds"),
    "plot": ("plot", "Figure 3 of the thesis from saved results"),
    "rollout": ("rollout", "roll out and draw the scripted split team"),
    "task-suite": ("task_suite", "the rover task suite and each task's scripted bounds"),
    "particle-study": ("particle_study", "the particle-spread study (mpe2 simple_spread_v3)"),
    "classics": ("classics.study", "single-agent classics (four rooms, taxi): OptionDQN vs flat DQN vs random choice"),
    "readme-tables": ("readme_tables", "copy the generated result tables into README.md (--check)"),
}

# what each command imports beyond the library, and the extra that brings it
ZOO_EXTRA_MODULES = ("optuna", "rliable", "threadpoolctl")


def command_summary(doc: str | None) -> str:
    """A command's description for its --help: the first paragraph of its module's docstring,
    on one line (its first line alone cuts a wrapped sentence short)."""
    first = (doc or "").strip().split("\n\n")[0]
    return " ".join(first.split())


def usage() -> str:
    """The script's help: its commands, one line each."""
    width = max(len(name) for name in COMMANDS)
    lines = [f"  {name:<{width}}  {what}" for name, (_, what) in COMMANDS.items()]
    return "usage: options-rl COMMAND [ARGS...]   (options-rl COMMAND --help for its flags)\n\ncommands:\n" + "\n".join(
        lines
    )


def main(argv: list[str] | None = None) -> None:
    """Run the command that `argv` (default sys.argv[1:]) names, as `python -m` would."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        raise SystemExit(0 if argv else 2)
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"options-rl: error: unknown command {name!r}; one of: {', '.join(COMMANDS)}", file=sys.stderr)
        raise SystemExit(2)
    missing = [m for m in ZOO_EXTRA_MODULES if importlib.util.find_spec(m) is None]
    if missing:
        print(
            f"options-rl {name}: error: the zoo's commands need the zoo extra ({', '.join(missing)} not installed): "
            "pip install 'options-rl[zoo]'",
            file=sys.stderr,
        )
        raise SystemExit(2)
    module = f"options_rl.zoo.{COMMANDS[name][0]}"
    sys.argv = [module, *rest]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
