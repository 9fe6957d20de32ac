"""The optional dependencies of the pip package (its extras) and a clear error when one is absent.

``pip install teleimpedance`` brings only the ROS-free core (numpy, scipy, pyyaml); each tool
checks, before any work, that the modules of its extra are importable and otherwise stops with
one line naming the extra to install. The extras themselves are declared in pyproject.toml.
"""

from __future__ import annotations

import importlib.util

# extra -> the top-level modules it provides (pyproject.toml's [project.optional-dependencies])
EXTRA_MODULES: dict[str, tuple[str, ...]] = {
    "export": ("rosbags", "h5py", "tqdm"),
    "plot": ("matplotlib",),
    "replay": ("pybullet",),
    "hardware": ("manifold3d", "trimesh", "schemdraw"),
    "lerobot": ("lerobot",),
    "learn": ("torch", "gymnasium"),
}


class MissingExtraError(ImportError):
    """A tool needs modules of an extra that is not installed (the message says which)."""


def missing_modules(modules: tuple[str, ...] | list[str]) -> list[str]:
    """Those of ``modules`` that cannot be imported."""
    return [m for m in modules if importlib.util.find_spec(m) is None]


def require_extra(
    extra: str, tool: str, modules: tuple[str, ...] | list[str] | None = None
) -> None:
    """Raise :class:`MissingExtraError` unless ``modules`` (default: the extra's) import.

    Args:
        extra: the extra's name, e.g. ``plot``.
        tool: what needs it, for the message (``teleimpedance-plot``).
        modules: the modules this use needs (a subset of the extra's, e.g. only h5py).
    """
    missing = missing_modules(list(modules if modules is not None else EXTRA_MODULES[extra]))
    if missing:
        raise MissingExtraError(
            f"{tool} needs {', '.join(missing)}, which is not installed: "
            f"pip install 'teleimpedance[{extra}]'"
        )
