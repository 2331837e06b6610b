"""The experiment zoo: the user's entry points (options-rl train|enjoy|explain|report|...).

It installs and imports as `options_rl.zoo`. The repository's `zoo/` folder is the same files
(options_rl/zoo links to it), so importing it as a top-level `zoo` would load a second copy of
every module (two classes of each name): that import is refused, naming the right command.
"""

if __name__ != "options_rl.zoo":
    raise ImportError(
        f"the zoo is the package options_rl.zoo, not {__name__!r} (a second copy of every module): "
        "run `python -m options_rl.zoo.COMMAND` or `options-rl COMMAND`, and import options_rl.zoo",
        name=__name__,  # runpy (`python -m zoo.X`) then prints it as one line
    )
