"""schemathesis hooks (scripts/schemathesis.sh loads them): what a JSON Schema cannot say.

The OpenAPI document says every rule a schema can (types, ranges, enums, lengths, counts).
Three fields hold languages it cannot describe: a scenario (TOML, docs/scenario.md), a
stakeholder file (the DSL, docs/dsl.md) and an override (`KEY=VALUE` naming a scenario key or
a stakeholder's parameter); and a trajectory's points must have increasing times and one
state per agent of the scenario. A *positive* case (a request the schema allows, which the
server must accept) gets those fields from valid samples here, chosen by the generated data
(so the cases still vary); every other part stays as generated. Negative cases are left as
generated: the server must refuse them.

A run's pace is kept at 10 or more (or `max`), and its scenario short, so that the runs the
test starts end in well under a second and never fill the server's run slots (a 503).
"""

import copy
import hashlib
import pathlib

import schemathesis
from schemathesis.core.parameters import ParameterLocation
from schemathesis.generation.meta import ComponentInfo
from schemathesis.generation.modes import GenerationMode
from schemathesis.transport.serialization import Binary

ROOT = pathlib.Path(__file__).resolve().parent.parent

# Short runs (a few tenths of a second simulated): the paper's road and cyclist unless said.
SCENARIOS = [
    "[time]\nlimit_s = 0.3\n",
    '[scenario]\nname = "short"\n[time]\nlimit_s = 0.5\ndt_s = 0.1\n',
    "[time]\nlimit_s = 0.2\n[supervision]\nenabled = false\n",
    "[time]\nlimit_s = 0.4\n[noise]\nseed = 7\n",
]

# The paper's stakeholders: distinct names, so that any subset of them compiles.
STAKEHOLDERS = [
    ("policymaker.reasons", (ROOT / "stakeholders/policymaker.reasons").read_text()),
    ("cyclist.reasons", (ROOT / "stakeholders/cyclist.reasons").read_text()),
    ("driver.reasons", (ROOT / "stakeholders/driver.reasons").read_text()),
]

# Overrides of scenario keys (valid whatever stakeholders a run has).
OVERRIDES = [
    ("time.limit_s", "0.2"),
    ("noise.seed", "3"),
    ("road.lane_width_m", "4.5"),
    ("agents.c1.speed_kmh", "6"),
]

RUN_PATHS = {("POST", "/v1/runs"), ("POST", "/v1/evaluate")}


def _pick(value, options):
    """One of `options`, chosen by a hash of the generated `value`."""
    digest = hashlib.sha256(repr(value).encode()).digest()
    return options[digest[0] % len(options)]


def _files(generated, as_bytes):
    """As many of the paper's stakeholder files as were generated (at most three)."""
    count = min(len(generated), len(STAKEHOLDERS))
    start = _pick(generated, range(len(STAKEHOLDERS)))
    chosen = [STAKEHOLDERS[(start + i) % len(STAKEHOLDERS)] for i in range(count)]
    if as_bytes:
        # As schemathesis holds a file part's bytes (a `str` to the schema's validator).
        return [Binary(text.encode()) for _, text in chosen]
    return [{"name": name, "text": text} for name, text in chosen]


def _overrides(generated, as_text):
    out = []
    for i, item in enumerate(generated[: len(OVERRIDES)]):
        key, value = _pick((i, item), OVERRIDES)
        if as_text or isinstance(item, str):
            out.append(f"{key}={value}")
        else:
            out.append({"key": key, "value": value})
    # One override per key: a repeated key is valid, but keep the runs as described.
    seen, unique = set(), []
    for o in out:
        key = o.split("=")[0] if isinstance(o, str) else o["key"]
        if key not in seen:
            seen.add(key)
            unique.append(o)
    return unique


def _pace(generated):
    if isinstance(generated, (int, float)) and not isinstance(generated, bool):
        return max(float(generated), 10.0)
    if isinstance(generated, str) and generated != "max":
        # A form's pace (a pattern of digits): in range and fast.
        return "10"
    return generated


# The schema's bounds on counts: a case beyond them is a negative one whatever its mode
# says (the coverage phase's near-boundary arrays), and is left as generated.
MAX_STAKEHOLDERS = 32
MAX_OVERRIDES = 64


def _beyond_counts(body):
    return len(body.get("stakeholders") or []) > MAX_STAKEHOLDERS or len(
        body.get("overrides") or []
    ) > MAX_OVERRIDES


def _run_json(body):
    body["scenario"] = _pick(body.get("scenario"), SCENARIOS)
    if body.get("stakeholders"):
        body["stakeholders"] = _files(body["stakeholders"], as_bytes=False)
    if body.get("overrides"):
        body["overrides"] = _overrides(body["overrides"], as_text=False)
    if "pace" in body and body["pace"] is not None:
        body["pace"] = _pace(body["pace"])


def _run_form(body):
    body["scenario"] = Binary(_pick(body.get("scenario"), SCENARIOS).encode())
    if body.get("stakeholders"):
        body["stakeholders"] = _files(body["stakeholders"], as_bytes=True)
    if body.get("overrides"):
        body["overrides"] = _overrides(body["overrides"], as_text=True)
    if "pace" in body:
        body["pace"] = _pace(body["pace"])


def _evaluate(body):
    if body.get("scenario") is not None:
        # The paper's road with its one cyclist, `c1`.
        body["scenario"] = _pick(body["scenario"], SCENARIOS)
    if body.get("stakeholders"):
        body["stakeholders"] = _files(body["stakeholders"], as_bytes=False)
    for i, point in enumerate(body.get("trajectory") or []):
        point["t_s"] = round(0.1 * i, 1)
        generated = (point.get("agents") or [None])[0] or point.get("vru")
        state = {k: generated[k] for k in ("x_m", "y_m", "heading_rad", "speed_mps")} if generated else {
            "x_m": 2.0, "y_m": -12.0, "heading_rad": 1.5708, "speed_mps": 1.389}
        point.pop("vru", None)
        point["agents"] = [{"id": "c1", **state}]


@schemathesis.hook
def before_call(context, case, kwargs):
    """Every phase's cases (examples, coverage, fuzzing, stateful) pass here just before they
    are sent. The valid body is sent in the case's place (the transport's keyword arguments
    win over the case's own), and the case is left as generated: schemathesis revalidates a
    case whose body a hook changed, and a body with file parts never validates as a JSON
    Schema, so the case would be taken for a negative one. (A failure's "reproduce" line
    shows the generated body, not the one sent.)"""
    meta = case.meta
    if meta is None or not meta.generation.mode.is_positive or not isinstance(case.body, dict):
        return
    # A component generated negative (the coverage phase marks it there) is left alone.
    if any(not c.mode.is_positive for c in (meta.components or {}).values()):
        return
    key = (case.operation.method.upper(), case.operation.path)
    if key not in RUN_PATHS:
        return
    generated = case.body
    if _beyond_counts(generated):
        return
    body = copy.deepcopy(generated)
    if key == ("POST", "/v1/evaluate"):
        _evaluate(body)
    elif (case.media_type or "").startswith("multipart/"):
        _run_form(body)
    else:
        _run_json(body)
    # Around schemathesis's tracking of the case's parts (its `__setattr__`): the case keeps
    # its generated body.
    object.__setattr__(case, "body", body)
    try:
        serialized = case.operation.schema.transport.serialize_case(case)
    finally:
        object.__setattr__(case, "body", generated)
    # schemathesis rechecks a case's components right after this hook, against the generated
    # body (it cannot see the body sent here), and its JSON Schema validator takes a body of
    # file parts for invalid whatever it holds: a positive form (31 files where 32 are
    # allowed) was judged negative after the server rightly accepted the valid one sent.
    # The recheck is done here, and the body, which is a valid one, kept positive (every
    # other component was positive above, and is left as it is).
    case._check_modifications()
    if case._meta.is_dirty():
        case._revalidate_metadata()
    if ParameterLocation.BODY in case._meta.components:
        # (The examples phase tracks no body component, and nothing to recheck.)
        case._meta.components[ParameterLocation.BODY] = ComponentInfo(mode=GenerationMode.POSITIVE)
    if all(c.mode.is_positive for c in case._meta.components.values()):
        case._meta.generation.mode = GenerationMode.POSITIVE
    for part in ("json", "data", "files"):
        if part in serialized:
            kwargs[part] = serialized[part]
