"""usvcosim: co-simulation middleware for COLREGs-compliant collision avoidance of formation-driving
water-jet USVs (thesis: Odin and Frigg, FFI).

One import name for the whole project: `usvcosim.contracts` (messages, topics, scenario, plant
interface, run summary), `usvcosim.services` (algorithms, service kinds, results, runtime, studies),
`usvcosim.fmus` (the plant model in C and its FMI 2.0 / 3.0 build), `usvcosim.cli` (the command).
See docs/ARCHITECTURE.md for the layers and which imports are allowed.
"""

def __getattr__(name: str) -> str:
    """`usvcosim.__version__`, looked up when asked: importlib.metadata is ~20 ms the command would
    otherwise pay before it can turn a Ctrl-C into a message."""
    if name != "__version__":
        raise AttributeError(f"module 'usvcosim' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("usvcosim")
    except PackageNotFoundError:  # a source tree that is not installed
        return "0+unknown"
