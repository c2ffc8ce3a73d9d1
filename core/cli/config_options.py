"""Command-line options of config fields, made from the fields themselves.

A field declared `bounded(..., flag="--num", metavar="N")` in core/config.py gets its option here: the flag,
metavar and choices from the metadata, the value type from the annotation, the help from the field's
docstring (checks.field_docs: the one source of help; nothing is repeated here) followed by the key and the
default, shown from the field's default. So a field's range, choices, default and help exist once.

An option's value is read back by its flag's own name (`--deepen-step` -> args.deepen_step, argparse's
dest), so whatever adds an option of that name sets that field.

Two flags are not one field each and keep a small hand-written adapter (ADAPTERS), documented below:
`--robustness K|auto` (K sets robustness.trials; `auto` turns on robustness.adaptive with its cap) and
`--pose-noise LEN,ANGLE` (one value with units that sets robustness.pose_noise_m and pose_noise_deg).
Their help is still the fields' docstrings, with what the adapter adds.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from graspstudio.core.checks import field_docs, number_text
from graspstudio.core.config import SECTIONS, ConfigBuilder
from graspstudio.core.run.adaptive import AUTO_MAX_TRIALS
from graspstudio.core.run.retrials import parse_pose_noise

AUTO = "auto"


def _flagged() -> dict[str, dataclasses.Field]:
    fields = {}
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            if "flag" in f.metadata:
                fields[f"{section}.{f.name}"] = f
    return fields


FLAGGED: dict[str, dataclasses.Field] = _flagged()
"""Every config field with a command-line flag, by `section.key`, in Config order."""


def flagged_keys(section: str) -> list[str]:
    """The `section.key`s of a section's fields that have a flag, in field order."""
    return [key for key in FLAGGED if key.split(".", 1)[0] == section]


def dest(key: str) -> str:
    """Where argparse keeps the value of config field `section.key`'s option: its flag's name."""
    return FLAGGED[key].metadata["flag"].lstrip("-").replace("-", "_")


def field_doc(key: str) -> str:
    """The docstring of config field `section.key` (whitespace folded)."""
    section, name = key.split(".", 1)
    return field_docs(SECTIONS[section]).get(name, "")


def default_value_text(key: str) -> str:
    """A field's default as --help shows it: 1000, 0.002, auto, off."""
    value = FLAGGED[key].default
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, (int, float)):
        return number_text(value)
    return "none" if value is None else str(value)


def option_help(keys: Iterable[str], *, default: str, extra: str = "") -> str:
    """The help of an option setting `keys`: their docstrings, `extra`, then `(keys; default: ...)`."""
    keys = list(keys)
    text = " ".join(doc for doc in [*(field_doc(k) for k in keys), extra] if doc)
    return f"{text} ({', '.join(keys)}; default: {default})".replace("%", "%%")  # argparse %-formats help


def _default_shown(shown: str, inherited: str | None) -> str:
    return f"{inherited}, else {shown}" if inherited else shown


def _value_type(key: str) -> Any:
    section, name = key.split(".", 1)
    hint = typing.get_type_hints(SECTIONS[section])[name]
    options = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    return options[0]


@dataclass(frozen=True)
class Adapter:
    """A flag that is not one field: how it is added, and how its value becomes config values."""

    keys: tuple[str, ...]
    """The fields it sets."""
    add: Callable[[Any, str | None, Any], None]
    """add(parser_or_group, inherited, default_override) adds the option."""
    values: Callable[[argparse.Namespace, ConfigBuilder, int | None], dict[str, Any]]
    """values(args, builder, default_trials): robustness-section values (empty when not given)."""


def robustness_trials(text: str) -> int | str:
    """--robustness: a whole number K, or `auto` (adaptive: stop once the Wilson interval is decided)."""
    if text.strip().lower() == AUTO:
        return AUTO
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number K or 'auto', got {text!r}") from None


def _add_trials(parser: Any, inherited: str | None, default: Any) -> None:
    shown = number_text(default) if default is not None else default_value_text("robustness.trials")
    parser.add_argument(
        "--robustness",
        type=robustness_trials,
        metavar=FLAGGED["robustness.trials"].metadata["metavar"],
        default=None,
        help=option_help(
            ["robustness.trials"],
            default=_default_shown(shown, inherited),
            extra=f"'auto': re-trials in batches of robustness.batch_trials until the Wilson interval "
            f"(robustness.confidence) lies wholly above or below --min-robustness, at most robustness.trials "
            f"(auto's default: {AUTO_MAX_TRIALS}).",
        ),
    )


def _trials_values(args: argparse.Namespace, builder: ConfigBuilder, default_trials: int | None) -> dict[str, Any]:
    trials = getattr(args, "robustness", None)
    current = builder.section("robustness")
    if trials == AUTO:
        # The cap: one set for an adaptive run before (run.json, --set robustness.trials=N), else the default.
        keep = current.adaptive and current.trials > 0
        return {"adaptive": True, "trials": current.trials if keep else AUTO_MAX_TRIALS}
    if trials is not None:
        return {"trials": trials, "adaptive": False}
    if default_trials is not None and current.trials == 0:
        return {"trials": default_trials}
    return {}


def _add_pose_noise(parser: Any, inherited: str | None, default: Any) -> None:
    keys = ["robustness.pose_noise_m", "robustness.pose_noise_deg"]
    shown = f"{number_text(FLAGGED[keys[0]].default * 1e3)}mm,{number_text(FLAGGED[keys[1]].default)}deg"
    parser.add_argument(
        "--pose-noise",
        metavar=FLAGGED[keys[0]].metadata["metavar"],
        default=None,
        help=option_help(
            keys, default=_default_shown(shown, inherited), extra="LEN with units mm|m, ANGLE with deg|rad."
        ),
    )


def _pose_noise_values(args: argparse.Namespace, builder: ConfigBuilder, default_trials: int | None) -> dict[str, Any]:
    text = getattr(args, "pose_noise", None)
    if text is None:
        return {}
    length_m, angle_deg = parse_pose_noise(text)
    return {"pose_noise_m": length_m, "pose_noise_deg": angle_deg}


ADAPTERS: dict[str, Adapter] = {
    "--robustness": Adapter(("robustness.trials",), _add_trials, _trials_values),
    "--pose-noise": Adapter(
        ("robustness.pose_noise_m", "robustness.pose_noise_deg"), _add_pose_noise, _pose_noise_values
    ),
}
"""The hand-written flags, by flag (each sets robustness-section fields)."""


def add_field_options(
    parser: Any, keys: Iterable[str], *, inherited: str | None = None, defaults: dict[str, Any] | None = None
) -> None:
    """Add the option of each config field `keys` names (an option shared by several fields once).

    `inherited`: where the defaults come from instead ("the run's": shown as "the run's, else X");
    `defaults`: a shown default other than the field's, by flag (--robustness of `graspstudio robustness`)."""
    added: set[str] = set()
    for key in keys:
        meta = FLAGGED[key].metadata
        flag = meta["flag"]
        if flag in added:
            continue
        added.add(flag)
        if flag in ADAPTERS:
            ADAPTERS[flag].add(parser, inherited, (defaults or {}).get(flag))
            continue
        kind = _value_type(key)
        shown = _default_shown(default_value_text(key), inherited)
        options: dict[str, Any] = {"default": None, "help": option_help([key], default=shown)}
        if kind is bool:
            options["action"] = "store_true"
        else:
            options["type"] = kind
            if "choices" in meta:
                options["choices"] = meta["choices"]
            else:
                options["metavar"] = meta.get("metavar")
        parser.add_argument(flag, **options)


def option_value(args: argparse.Namespace, key: str) -> Any:
    """The value given to the option of config field `section.key` (None when left out or not an option)."""
    return getattr(args, dest(key), None)


def apply_field_options(builder: ConfigBuilder, args: argparse.Namespace, *, default_trials: int | None = None) -> None:
    """Lay the config-field options given in `args` on `builder` (one layer, errors name the flags).

    `default_trials`: robustness.trials when neither --robustness nor the layers so far give any."""
    values: dict[str, dict[str, Any]] = {}
    for key, f in FLAGGED.items():
        if f.metadata["flag"] in ADAPTERS:
            continue
        value = option_value(args, key)
        if value is not None:
            section, name = key.split(".", 1)
            values.setdefault(section, {})[name] = value
    for adapter in ADAPTERS.values():
        adapted = adapter.values(args, builder, default_trials)
        if adapted:
            values.setdefault("robustness", {}).update(adapted)
    builder.apply(values)
