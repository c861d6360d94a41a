"""Coordinator configuration (YAML or JSON file, every field optional) and its translation into
the pure modules' settings. Units: SI unless the key says otherwise (``limit_mm``)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.option_values import endpoint
from fleetcal.cells.plain_numbers import refuse_lax_numbers
from fleetcal.fleet.detector import ChartLimits, TriggerConfig, fleet_arl0
from fleetcal.fleet.keys import check_name, shard_prefix
from fleetcal.fleet.scheduler import SchedulerConfig
from fleetcal.fleet.zenoh_overrides import override_conflict


class ConfigShapeError(ValueError):
    """The file parsed, but its top level is not a mapping of fields."""


class FileValueError(ValueError):
    """The config file's own values are refused, where a command-line flag replaces one of
    them: the next start without the flag would fail, so this one does too, naming the file."""

    def __init__(self, errors: list[Any]) -> None:
        super().__init__("the config file's values are refused")
        self.errors = errors


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")

    @model_validator(mode="before")
    @classmethod
    def _plain_numbers(cls, data: Any) -> Any:
        """YAML's ``true`` is not 1 and ``"9464"`` is not a port: the scenario files' rule."""
        return refuse_lax_numbers(cls, data)


def readable_file(path: str | None) -> str | None:
    """A file zenoh will open at start: checked here, so its absence is a config error that
    names the field rather than a listen failure."""
    if path is None:
        return path
    p = Path(path)
    if not p.exists():
        raise ValueError("file not found")
    if p.is_dir():
        raise ValueError("is a directory, not a file")
    if not p.is_file():  # /dev/null, a FIFO: zenoh would read nothing (or block)
        raise ValueError("is not a regular file")
    if not os.access(p, os.R_OK):
        raise ValueError("file not readable (permissions)")
    return path


def open_to_others(path: str | None) -> int | None:
    """The permission bits of a file group or others may read (None: private, or no file)."""
    if path is None:
        return None
    try:
        mode = os.stat(path).st_mode & 0o777
    except OSError:
        return None
    return mode if mode & 0o077 else None


class TriggerSettings(_Strict):
    limit_mm: float = Field(0.5, gt=0, description="hard error limit: always recalibrate above")
    use_limit: bool = True
    use_cusum: bool = True
    use_ewma: bool = True
    payload_change_kg: float | None = Field(0.5, gt=0)
    maintenance_period_s: float | None = Field(None, gt=0)
    sample_period_s: float = Field(1.0, gt=0, description="chart sampling period, sim time")
    baseline_n: int = Field(30, ge=5)
    sigma_floor_um: float = Field(5.0, gt=0)


class FalseAlarmBudget(_Strict):
    """One false drift alarm per ``horizon_s`` across ``fleet_size`` robots, by default one per
    8-hour shift across 1000 robots (see docs/fleet.md for the resulting ARL)."""

    fleet_size: int = Field(1000, ge=1)
    horizon_s: float = Field(8 * 3600.0, gt=0)
    false_alarms: float = Field(1.0, gt=0)
    cusum_k: float = Field(0.5, gt=0)
    ewma_lambda: float = Field(0.1, gt=0, le=1)


class SchedulerSettings(_Strict):
    k_per_cell: int = Field(1, ge=1)
    ack_timeout_s: float = Field(0.5, gt=0)
    max_attempts: int = Field(6, ge=1)
    calibration_timeout_s: float = Field(600.0, gt=0)
    aging_per_s: float = Field(0.01, ge=0)
    reserve_after_s: float = Field(30.0, ge=0)


class Workspace(_Strict):
    base_m: tuple[float, float, float]
    reach_m: float = Field(gt=0)


class AuthSettings(_Strict):
    """zenoh ``transport/auth/usrpwd``: the coordinator's own credentials, and the dictionary
    file (``user:password`` lines) it checks connecting robots against."""

    user: str | None = None
    password: str | None = None
    dictionary_file: str | None = None

    _file = field_validator("dictionary_file")(readable_file)


class TlsSettings(_Strict):
    """zenoh ``transport/link/tls`` (file paths, PEM). With ``enable_mtls`` every connecting
    session must show a certificate signed by ``root_ca_certificate``; its common name is the
    subject the access-control policy matches (``cert_common_names``)."""

    root_ca_certificate: str | None = None
    listen_private_key: str | None = None
    listen_certificate: str | None = None
    enable_mtls: bool = False
    connect_private_key: str | None = None
    connect_certificate: str | None = None
    verify_name_on_connect: bool = True

    _files = field_validator(
        "root_ca_certificate",
        "listen_private_key",
        "listen_certificate",
        "connect_private_key",
        "connect_certificate",
    )(readable_file)

    def zenoh_keys(self) -> dict[str, Any]:
        return {k: v for k, v in self.model_dump().items() if v is not None}


class AdmissionSettings(_Strict):
    """Which robot ids get a place in the registry (and the journal). With a declared
    ``fleet`` only those ids, each in its own cell; otherwise enrolment of unknown ids, at most
    ``max_robots`` in all, ``enrol_per_s`` new ones a second (bursts of ``enrol_burst``) and
    ``enrol_per_message`` per sample (one batch cannot fill the registry; the default is above
    any one cell's gateway batch, so a real cell enrols at once). At the cap, a robot
    seen fewer than ``evict_max_records`` times and silent for ``evict_after_s`` (never
    calibrated, nothing in flight or waiting) makes room for a new one: strangers' ids do not
    hold the registry for good."""

    max_robots: int = Field(10_000, ge=1, le=1_000_000)
    enrol_per_s: float = Field(500.0, gt=0)
    enrol_burst: int = Field(5_000, ge=1)
    enrol_per_message: int = Field(1024, ge=1)
    evict_after_s: float = Field(60.0, gt=0)
    evict_max_records: int = Field(100, ge=0)


def is_loopback(endpoint: str) -> bool:
    """tcp/127.0.0.1:7447, tls/localhost:7447, tcp/[::1]:7447, unixsock-stream/... are local."""
    proto, _, rest = endpoint.partition("/")
    if proto.startswith("unixsock"):
        return True
    host = rest.split("#", 1)[0].split("?", 1)[0].rsplit(":", 1)[0].strip("[]")
    host = host.split("%", 1)[0]  # an IPv6 zone
    return host == "localhost" or host == "::1" or host.startswith("127.")


class AclSettings(_Strict):
    """Generate the access-control policy from the declared ``fleet``: one credential per
    robot (``per: robot``, subject = robot id) or per cell gateway (``per: cell``, subject =
    cell), matched by username or certificate common name (see fleetcal/fleet/acl.py)."""

    per: Literal["robot", "cell"] = "robot"
    subject: Literal["usernames", "cert_common_names"] = "usernames"
    operators: list[str] = Field(default_factory=lambda: ["operator"])


#: zenoh settings the coordinator config sets through its own fields: the field to use instead
_ZENOH_OWNED = {
    "mode": "'router'",
    "listen/endpoints": "'listen'",
    "connect/endpoints": "'connect'",
    "transport/auth": "'auth'",
    "transport/link/tls": "'tls'",
    "access_control": "'access_control' or 'acl'",
}


class CoordinatorConfig(_Strict):
    site: str = "site"
    group: str | None = Field(
        None, description="cell group of a sharded site: this coordinator owns its cells only"
    )
    listen: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    connect: list[str] = Field(default_factory=list)
    router: bool = False
    db: str = "fleetcal-coordinator.db"
    fsync: bool = False
    http_port: int = Field(9464, ge=0, le=65535, description="0 turns the HTTP page off")
    stale_after_s: float = Field(
        3.0, gt=0, description="longest silence before a robot is offline (the cap)"
    )
    stale_periods: float = Field(5.0, gt=1, description="silence in the robot's own periods")
    stale_floor_s: float = Field(1.0, gt=0, description="shortest silence that is offline")
    restart_grace_s: float = Field(
        10.0, ge=0, description="after a restart, time for robots to reconnect before stale"
    )
    snapshot_every_s: float = Field(10.0, gt=0)
    log_interval_s: float = Field(
        10.0, gt=0, description="at most one log line per rejection reason per interval"
    )
    triggers: TriggerSettings = Field(default_factory=TriggerSettings)
    budget: FalseAlarmBudget = Field(default_factory=FalseAlarmBudget)
    scheduler: SchedulerSettings = Field(default_factory=SchedulerSettings)
    overlaps: list[tuple[str, str]] = Field(default_factory=list)
    overlap_groups: list[list[str]] = Field(default_factory=list)
    workspaces: dict[str, Workspace] = Field(default_factory=dict)
    auth: AuthSettings = Field(default_factory=AuthSettings)
    tls: TlsSettings | None = None
    access_control: dict[str, Any] | None = None
    acl: AclSettings | None = None
    fleet: dict[str, list[str]] | None = Field(
        None, description="declared fleet, cell -> robot ids: only these are admitted"
    )
    admission: AdmissionSettings = Field(default_factory=AdmissionSettings)
    zenoh: dict[str, Any] = Field(default_factory=dict, description="raw zenoh config overrides")

    @field_validator("site")
    @classmethod
    def _site(cls, v: str) -> str:
        return check_name(v, "site")

    @field_validator("group")
    @classmethod
    def _group(cls, v: str | None) -> str | None:
        return v if v is None else check_name(v, "group")

    @property
    def prefix(self) -> str:
        """The shard prefix of every key this coordinator serves (``site`` or ``site/group``)."""
        return shard_prefix(self.site, self.group)

    @field_validator("fleet")
    @classmethod
    def _fleet(cls, v: dict[str, list[str]] | None) -> dict[str, list[str]] | None:
        if v is None:
            return v
        seen: set[str] = set()
        for cell, robots in v.items():
            check_name(cell, "cell")
            for r in robots:
                if check_name(r, "robot") in seen:
                    raise ValueError(f"robot {r!r} declared in two cells")
                seen.add(r)
        return v

    @property
    def authenticated(self) -> bool:
        """Connecting sessions must prove who they are (usrpwd dictionary or mutual TLS)."""
        return bool(self.auth.dictionary_file) or bool(self.tls and self.tls.enable_mtls)

    @field_validator("db")
    @classmethod
    def _db_path(cls, v: str) -> str:
        if not v.strip():
            raise ValueError(
                "expected the journal's file path (e.g. fleetcal-coordinator.db), not an empty name"
            )
        return v

    @field_validator("listen", "connect")
    @classmethod
    def _endpoints(cls, v: list[str]) -> list[str]:
        """Each a zenoh locator, checked here: zenoh's own error names its Rust source file
        and reads like a port in use."""
        for text in v:
            try:
                endpoint(str(text), "")
            except ConfigError as exc:
                raise ValueError(exc.message) from None
        return v

    @model_validator(mode="after")
    def _unauthenticated_is_loopback_only(self) -> CoordinatorConfig:
        """Without authentication anyone who reaches the port can act as any robot, so the
        unauthenticated mode is for development on 127.0.0.1 only."""
        if self.acl is not None and (self.fleet is None or self.access_control is not None):
            raise ValueError("acl needs a declared fleet and replaces access_control")
        if self.acl is not None and not self.authenticated:
            raise ValueError(
                "acl: needs auth.dictionary_file or tls.enable_mtls: its policy denies every "
                "session it cannot identify, so without authentication no robot gets through"
            )
        owned = {k: f"is set by the field {f}: use that field" for k, f in _ZENOH_OWNED.items()}
        if not self.authenticated:
            owned["scouting/multicast"] = (
                "turns on multicast scouting, which needs auth (auth.dictionary_file or "
                "tls.enable_mtls): unauthenticated, the coordinator stays on loopback"
            )
        clash = override_conflict(self.zenoh, owned)
        if clash is not None:  # a parent key resets its children: give nested keys as paths
            raise ValueError(f"zenoh: key {clash[0]!r} {clash[1]}")
        if not self.authenticated:
            exposed = [e for e in self.listen if not is_loopback(e)]
            if exposed:
                raise ValueError(
                    f"listen: endpoint(s) {exposed} are not loopback: turn on auth "
                    "(auth.dictionary_file or tls.enable_mtls) before listening beyond 127.0.0.1"
                )
        return self

    @model_validator(mode="after")
    def _exclusions_name_real_robots(self) -> CoordinatorConfig:
        """An exclusion that names no robot of the fleet (a typo, a robot left out of
        `fleet`) or pairs a robot with itself would never hold two robots apart: refused,
        rather than calibrating both at once."""
        fleet = self.declared()
        named: list[tuple[str, list[str]]] = [
            (f"overlaps.{i}", list(p)) for i, p in enumerate(self.overlaps)
        ]
        named += [(f"overlap_groups.{i}", list(g)) for i, g in enumerate(self.overlap_groups)]
        for where, ids in named:
            twice = sorted({r for r in ids if ids.count(r) > 1})
            if twice:
                raise ValueError(
                    f"{where}: names {twice[0]!r} twice; an exclusion needs two robots"
                )
        if fleet is None:
            return self
        named += [(f"workspaces.{r}", [r]) for r in self.workspaces]
        for where, ids in named:
            unknown = [r for r in ids if r not in fleet]
            if unknown:
                raise ValueError(
                    f"{where}: {unknown[0]!r} is not in the declared fleet "
                    f"({', '.join(sorted(fleet)[:8])}{', ...' if len(fleet) > 8 else ''})"
                )
        return self

    def access_policy(self) -> dict[str, Any] | None:
        """The zenoh ``access_control`` section: given as is, or generated by ``acl``."""
        if self.acl is None:
            return self.access_control
        from fleetcal.fleet.acl import fleet_acl

        return fleet_acl(
            self.prefix,
            self.fleet or {},
            per=self.acl.per,
            subject=self.acl.subject,
            operators=self.acl.operators,
        )

    def declared(self) -> dict[str, str] | None:
        """Declared robot -> cell, or None when robots enrol."""
        if self.fleet is None:
            return None
        return {r: cell for cell, robots in self.fleet.items() for r in robots}

    @classmethod
    def load(cls, path: str | Path | None, **overrides: Any) -> CoordinatorConfig:
        data: Any = {}
        if path is not None:
            text = Path(path).read_text()
            data = json.loads(text) if str(path).endswith(".json") else yaml.safe_load(text)
            if data is None:  # an empty or comment-only file: a truncated deploy, not defaults
                raise ConfigShapeError(
                    "is empty: expected a mapping of keys (site: ..., listen: [...]); for every "
                    "default, leave out --config"
                )
            if not isinstance(data, dict):
                raise ConfigShapeError(
                    "expected a mapping of keys at the top level (site: ..., listen: [...]), "
                    f"not a {type(data).__name__}"
                )
        given = {k: v for k, v in overrides.items() if v is not None}
        if any(k in data for k in given):  # a flag replaces a value: the file must still hold
            try:
                cls.model_validate(data)
            except ValidationError as exc:
                raise FileValueError(exc.errors()) from None
        data.update(given)
        return cls.model_validate(data)

    def trigger_config(self) -> TriggerConfig:
        t = self.triggers
        return TriggerConfig(
            limit_m=t.limit_mm * 1e-3,
            use_limit=t.use_limit,
            use_cusum=t.use_cusum,
            use_ewma=t.use_ewma,
            payload_change_kg=t.payload_change_kg,
            maintenance_period_s=t.maintenance_period_s,
            sample_period_s=t.sample_period_s,
            baseline_n=t.baseline_n,
            sigma_floor_m=t.sigma_floor_um * 1e-6,
        )

    def chart_limits(self) -> ChartLimits:
        b = self.budget
        arl0 = fleet_arl0(b.fleet_size, self.triggers.sample_period_s, b.horizon_s, b.false_alarms)
        return ChartLimits.for_arl(arl0, k=b.cusum_k, lam=b.ewma_lambda)

    def overlap_pairs(self) -> frozenset[frozenset[str]]:
        pairs = [tuple(p) for p in self.overlaps]
        for g in self.overlap_groups:
            pairs += [(a, b) for i, a in enumerate(g) for b in g[i + 1 :]]
        if self.workspaces:
            from fleetcal.fleet.overlap import overlapping_pairs

            ws = {r: (w.base_m, w.reach_m) for r, w in self.workspaces.items()}
            pairs += overlapping_pairs(ws)
        return SchedulerConfig.pairs(pairs)

    def scheduler_config(self) -> SchedulerConfig:
        s = self.scheduler
        return SchedulerConfig(
            k_per_cell=s.k_per_cell,
            overlaps=self.overlap_pairs(),
            ack_timeout_s=s.ack_timeout_s,
            max_attempts=s.max_attempts,
            calibration_timeout_s=s.calibration_timeout_s,
            aging_per_s=s.aging_per_s,
            reserve_after_s=s.reserve_after_s,
        )
