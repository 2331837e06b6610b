"""Domains for options-rl. Knows nothing of `options_rl` or `zoo`.

They install and import as `options_rl.envs`; the repository's `envs/` folder is the same files
(options_rl/envs links to it), so a top-level `import envs` would load a second copy of every
module: it is refused, naming the right import.
"""

if __name__ != "options_rl.envs":
    raise ImportError(
        f"the domains are the package options_rl.envs, not {__name__!r} (a second copy of every module): "
        "import options_rl.envs (for instance `from options_rl.envs.multi_rover import RoverConfig`)",
        name=__name__,  # runpy (`python -m zoo.X`) then prints it as one line
    )
