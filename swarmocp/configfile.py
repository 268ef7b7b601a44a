"""Reading training-config files: a preset name or a TOML file with an optional base preset.

Shared by :func:`pinn.load_config` and :func:`nashq.load_config`, so both accept
the same file format and report the same errors.
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["read_config_spec"]


def read_config_spec(spec: str | Path, presets: Sequence[str]
                     ) -> tuple[str | None, dict[str, Any], str]:
    """Parse ``spec``: a preset name, or a ``.toml`` file of overrides.

    Returns
    -------
    base : str or None
        The preset to start from (the name itself, or the file's ``preset`` key).
    overrides : dict
        The file's other keys (empty for a preset name).
    source : str
        ``spec`` as text, for error messages.
    """
    source = str(spec)
    if source in presets:
        return source, {}, source
    path = Path(source)
    if path.suffix != ".toml":
        raise ValueError(f"`config` must be a preset ({', '.join(presets)}) or a .toml file; "
                         f"got {source!r}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"cannot read config file {source!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{source}: not a TOML text file (byte {exc.start} is not UTF-8)"
                         ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source}: malformed TOML: {exc}") from None
    base = data.pop("preset", None)
    if base is not None and base not in presets:
        raise ValueError(f"{source}: `preset` must be one of {sorted(presets)}; got {base!r}")
    return base, data, source
