"""``--scene`` TOML files, and the settings of a command: the defaults < the scene file < the command line."""

from __future__ import annotations

import argparse
import difflib
from pathlib import Path

from .. import errors
from .options import COMMAND_DEFAULTS, DEFAULTS, _option, _parse, read_text_file
from .transfer_function import _preset_source

#: Options that may be given several times (argparse's append): a list of their values.
REPEATABLE = ("clip_plane",)
#: Scene-file keys whose relative paths are relative to the scene file's folder.
PATH_KEYS = ("file", "camera", "colormap", "output", "save_camera", "stats_json")


def _read_scene(path, keys):
    """The scene file's settings (keys as option dests; relative paths made relative to its folder)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise errors.MissingDependencyError(
                f"--scene {path}: reading TOML scene files on Python < 3.11 needs the tomli package, "
                "which is not installed; install it with: pip install tomli") from None
    path = Path(path)
    text = read_text_file(path, f"{path}: no such file (--scene)", f"{path}: cannot read the scene file")
    try:
        scene = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise errors.ReadError(f"{path}: not a valid TOML scene file ({exc})") from None
    settings = {}
    for key, value in scene.items():
        name = key.replace("-", "_")
        if name not in keys:
            close = difflib.get_close_matches(name, keys, n=1)
            hint = f" (did you mean {close[0].replace('_', '-')!r}?)" if close else ""
            raise errors.InvalidParameterError(
                f"{path}: unknown key {key!r}{hint}; the keys are the long options of hybridvr render: "
                f"{', '.join(k.replace('_', '-') for k in sorted(keys))}")
        if name in PATH_KEYS and isinstance(value, str) and value not in ("outside", "inside"):
            if name != "colormap" or _preset_source(value) is not None:
                value = _relative_to(path.parent, value, name)
        settings[name] = _parse(name, value, lambda k: f"{path}: {k.replace('_', '-')} =")
    return settings


def _relative_to(folder, value, name):
    if name == "colormap":
        file, preset = _preset_source(value)
        joined = str(folder / file) if not Path(file).is_absolute() else file
        return joined if preset is None else f"{joined}:{preset}"
    return value if Path(value).is_absolute() else str(folder / value)


def _settings(args, parser):
    """The command's settings: built-in defaults < the --scene file < the command line."""
    command = args.command
    given = {k: v for k, v in vars(args).items() if v is not None and k not in ("command", "scene")}
    settings = {**DEFAULTS, **COMMAND_DEFAULTS[command]}
    scene = getattr(args, "scene", None)
    if scene is not None:
        keys = [a.dest for a in parser.subparser_actions["render"] if a.dest not in ("help", "scene")]
        settings.update(_read_scene(scene, keys))
    for key, value in given.items():
        if key in REPEATABLE:  # each use of the option on its own, so an error shows the one at fault
            settings[key] = [item for one in value for item in _parse(key, one, _option)]
        else:
            settings[key] = _parse(key, value, _option)
    names = {a.dest for a in parser.subparser_actions[command]} - {"help"}
    return argparse.Namespace(command=command, **{k: settings.get(k) for k in names})
