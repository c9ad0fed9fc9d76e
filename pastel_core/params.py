"""``ReconstructParams``: one config per stage, composed for the per-scene job,
and the dotted ``key=value`` overrides the CLI and the ablations apply to it.

It holds the ten stage configs, ingest to evaluate, one field each; reads
overrides from a JSON, TOML or YAML file and from ``--set`` assignments (the
file first, then the assignments); and lists every leaf field with its default
and description for the CLI's help. Defaults follow the paper.
"""

import json
import tomllib
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from pastel_core.errors import ConfigError
from pastel_core.estimate.stage import EstimateConfig
from pastel_core.evaluate.stage import EvaluateConfig
from pastel_core.expand.stage import ExpandConfig
from pastel_core.fit.config import FitConfig
from pastel_core.panorama.stage import PanoramaConfig
from pastel_core.prior.stage import PriorConfig
from pastel_core.refine.stage import RefineConfig
from pastel_core.render.stage import RenderConfig
from pastel_core.scenes.stage import IngestConfig
from pastel_core.trajectory.config import TrajectoryConfig

M = TypeVar("M", bound=BaseModel)


class ReconstructParams(BaseModel):
    """Parameters of ``reconstruct_scene``, one field per stage."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    ingest: IngestConfig = Field(default_factory=IngestConfig, description="Stage 1: ingest and validate the scene.")
    estimate: EstimateConfig = Field(default_factory=EstimateConfig,
                                     description="Stage 2: estimate poses and dynamic masks the dataset lacks.")
    panorama: PanoramaConfig = Field(default_factory=PanoramaConfig, description="Stage 3: panoramic alignment.")
    trajectory: TrajectoryConfig = Field(default_factory=TrajectoryConfig, description="Stage 4: trajectories.")
    expand: ExpandConfig = Field(default_factory=ExpandConfig, description="Stage 5a: comprehensive view expansion.")
    prior: PriorConfig = Field(default_factory=PriorConfig, description="Stage 5b: generative prior.")
    fit: FitConfig = Field(default_factory=FitConfig, description="Stage 6a: fit the 4D Gaussians to the input.")
    refine: RefineConfig = Field(default_factory=RefineConfig, description="Stage 6b: strategic supervision.")
    render: RenderConfig = Field(default_factory=RenderConfig, description="Stage 6c: renders and exports.")
    evaluate: EvaluateConfig = Field(default_factory=EvaluateConfig, description="Stage 7: evaluation protocol.")

    @model_validator(mode="after")
    def _alpha_resolvable(self) -> "ReconstructParams":
        self.panorama.for_directions(self.trajectory.num_directions)  # alpha = 360 / M needs M >= 3
        return self


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"refine.unreliable_ssim=0.1"`` -> ``("refine.unreliable_ssim", 0.1)``.

    The value is read as JSON (numbers, booleans, null, lists) and kept as a
    string when it is not JSON (``prior.backend=inpaint``).
    """
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text!r}: expected KEY=VALUE, e.g. refine.unreliable_ssim=0.1")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return key.strip(), value


def with_overrides(params: M, overrides: dict[str, Any], origin: str = "--set") -> M:
    """A validated copy of ``params`` with dotted keys replaced.

    Raises:
        ConfigError: naming the key when it does not exist or its value is invalid.
    """
    data = params.model_dump(mode="json")
    for key, value in overrides.items():
        node, fields, model = data, key.split("."), type(params)
        for depth, name in enumerate(fields):
            known = model.model_fields if isinstance(model, type) and issubclass(model, BaseModel) else {}
            if name not in known:
                where = ".".join(fields[:depth]) or "the top level"
                raise ConfigError(f"{origin}: unknown key {key!r} (no field {name!r} in {where}; "
                                  f"known: {', '.join(sorted(known))})")
            if depth == len(fields) - 1:
                node[name] = value
            else:
                node, model = node[name], known[name].annotation
    try:
        return type(params).model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        if not first["loc"]:  # a check across stages: the message names the keys
            raise ConfigError(f"{origin}: {first['msg'].removeprefix('Value error, ')}") from None
        loc = ".".join(str(p) for p in first["loc"])
        raise ConfigError(f"{origin}: {loc}: {first['msg']} (got {first.get('input')!r})") from None


def params_yaml(params: BaseModel) -> str:
    """``params`` fully resolved as YAML (every field, nested like the model): ``--config`` reads it back to
    the same parameters, so a run folder's ``params.yaml`` repeats the run."""
    header = ("# every parameter of this run, resolved (preset, --config, --set); repeat the run with\n"
              "#   pastel run SCENE --out OUT --config params.yaml\n")
    return header + yaml.safe_dump(params.model_dump(mode="json"), sort_keys=False, allow_unicode=True)


def _flatten(data: dict, prefix: str = "") -> dict[str, Any]:
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def read_config_file(path: Path) -> dict[str, Any]:
    """Dotted overrides from a JSON, TOML or YAML file of (nested) ReconstructParams fields."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the config file ({exc.strerror})") from None
    try:
        if path.suffix == ".toml":
            data = tomllib.loads(text)
        elif path.suffix in (".yaml", ".yml"):
            data = yaml.safe_load(text) or {}
        else:
            data = json.loads(text)
    except (ValueError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: not valid {path.suffix.lstrip('.') or 'JSON'}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of stage names to settings, got {type(data).__name__}")
    return _flatten(data)


def load_params(config_file: Path | None = None, assignments: tuple[str, ...] = (),
                base: ReconstructParams | None = None) -> ReconstructParams:
    """``base`` (default: the defaults), then the config file, then ``--set`` assignments (later wins)."""
    params = base or ReconstructParams()
    if config_file is not None:
        params = with_overrides(params, read_config_file(config_file), origin=str(config_file))
    if assignments:
        params = with_overrides(params, dict(parse_assignment(a) for a in assignments))
    return params


def describe_fields(model: type[BaseModel] = ReconstructParams, prefix: str = "") -> list[tuple[str, str, str]]:
    """``(dotted key, default, description)`` of every leaf field: the CLI's help."""
    rows = []
    for name, field in model.model_fields.items():
        annotation = field.annotation
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            rows += describe_fields(annotation, f"{prefix}{name}.")
            continue
        default = field.get_default(call_default_factory=True)
        shown = default.value if hasattr(default, "value") else default
        rows.append((f"{prefix}{name}", json.dumps(shown, default=str), field.description or ""))
    return rows
