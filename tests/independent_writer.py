"""A recording program that knows only ``docs/recording-format.md``: its own reach, gaze, glove
and clock models, written as MCAP files (with the ``mcap`` library) or as the CSV layout that
``pipeline import`` reads.

It imports nothing of the project: the schema texts are read from the document's JSON blocks,
the topic, joint and sensor names are spelled here as the document gives them. What it plants
differs from the synthetic rig on purpose:

* reaches with a skewed beta speed profile (peak at 37.5 % of the movement, a long
  deceleration), curved around the obstacle and ending with the palm 3 cm before the target's
  centre;
* a head that sways (objects move in the scene image; only differences are meaningful);
* gaze that lands on the target at a planted fraction of the movement per subject (lag), and in
  obstacle trials visits the obstacle first;
* device clocks counting from boot or from 1970 with drift, a session that starts long after
  sync pulse 0, one late and one missing pulse per device, blinks, exact duplicate messages,
  ``seq`` counters starting anywhere;
* no ground truth in the files: the truth comes back from :func:`generate_trial` only.

Used by ``tests/test_user_data_graph.py``; ``python tests/independent_writer.py OUT`` writes a
small cohort.
"""

from __future__ import annotations

import csv
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.writer import Writer
from scipy.special import betainc

DOC = Path(__file__).resolve().parents[1] / "docs" / "recording-format.md"

TOPIC_SCHEMA = {
    "/gaze": "reach_grasp.Gaze",
    "/imu/joints": "reach_grasp.ImuJoints",
    "/glove": "reach_grasp.Glove",
    "/stereo/points": "reach_grasp.StereoPoints",
    "/sync": "reach_grasp.SyncPulse",
    "/events": "reach_grasp.Event",
}
RATE_HZ = {"gaze": 25.0, "imu": 25.0, "glove": 25.0, "stereo": 100.0}


def _doc_order(label: str) -> list[str]:
    """A name order as the document's prose gives it (``label``: ``IMU joint order``...)."""
    text = " ".join(DOC.read_text().split())
    match = re.search(re.escape(label) + r" \(`\w+`\): ([a-z0-9_, ]+)\.", text)
    if match is None:
        raise ValueError(f"{DOC} does not give the {label}")
    return [name.strip() for name in match.group(1).split(",")]


IMU_JOINTS = _doc_order("IMU joint order")
GLOVE_SENSORS = _doc_order("Glove sensor order")
CAMERA = {"fx": 500.0, "fy": 500.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480}
FIXATION_PX = 25.0  # the document's fixation radius: the planted landing is where gaze enters it

# hand DoF (rad): at rest, most open (peak aperture), closed on the object
DOF_REST = np.array([0.4, 0.3, 0.2, 0.3, 0.3, 0.3, 0.3, 0.3, 0.1])
DOF_OPEN = np.array([0.6, 0.1, 0.05, 0.05, 0.05, 0.05, 0.05, 0.1, 0.3])
DOF_GRASP = np.array([0.8, 0.6, 0.5, 0.8, 0.7, 0.8, 0.7, 0.9, 0.1])
PEAK_APERTURE = 0.65  # fraction of the reach
# IMU joint angles (rad) at rest and at the target (a reach forward and slightly out)
Q_REST = np.array([0.0, 0.05, 0.0, 0.25, 0.15, 0.1, 1.4, 0.2, 0.0, 0.1])
Q_REACH = np.array([0.02, 0.18, 0.05, 0.95, 0.3, 0.0, 0.7, 0.4, 0.05, -0.1])


@dataclass(frozen=True)
class TrialPlan:
    """What one trial plants (master-clock seconds from the start of the recording)."""

    subject: str
    trial: int
    condition: str
    lag: float  # percent of the movement at which the gaze enters the target's radius
    seed: int
    session_start_s: float = 100.0  # master time of the first sample (pulse 0 at master 0)
    movement_s: float = 1.0
    target: tuple[float, float, float] = (0.10, 0.34, 0.06)
    beta: tuple[float, float] = (2.5, 3.5)
    clocks: dict = field(default_factory=dict)  # device -> (offset s, drift)


def schema_texts(doc: Path = DOC) -> dict[str, bytes]:
    """The JSON Schema of every ``reach_grasp.*`` title in the document, as bytes."""
    out = {}
    for block in re.findall(r"```json\n(.*?)\n```", doc.read_text(), flags=re.S):
        schema = json.loads(block)
        if str(schema.get("title", "")).startswith("reach_grasp."):
            out[schema["title"]] = block.encode()
    missing = set(TOPIC_SCHEMA.values()) - set(out)
    if missing:
        raise ValueError(f"{doc} shows no schema for {sorted(missing)}")
    return out


def _camera_basis(eye: np.ndarray, look_at: np.ndarray) -> np.ndarray:
    f = (look_at - eye) / np.linalg.norm(look_at - eye)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    return np.stack([r, np.cross(f, r), f])  # u right, v down, depth


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x**2)


def _saccade(t: np.ndarray, t_start: float, a: np.ndarray, b: np.ndarray, dur: float = 0.045):
    return a + (b - a) * _smoothstep((t - t_start) / dur)[:, None]


class _Motion:
    """The noise-free motion of one trial as functions of master time (s from the start)."""

    def __init__(self, plan: TrialPlan, rng: np.random.Generator):
        self.plan = plan
        self.t_cue = 1.5 + 0.5 * rng.random()
        self.t_onset = self.t_cue + 0.3 + 0.1 * rng.random()
        self.t_arm = self.t_onset + plan.movement_s
        self.t_grasped = self.t_arm + 0.06 + 0.08 * rng.random()
        self.t_end = self.t_grasped + 2.0
        self.start = np.array([0.0, 0.0, 0.05]) + rng.normal(0, 0.004, 3)
        self.target = np.asarray(plan.target, float)
        self.rest = self.target + np.array([-0.01, -0.03, 0.0])  # palm before the object
        d = self.rest - self.start
        self.side = np.array([-d[1], d[0], 0.0]) / np.hypot(d[0], d[1])  # left of the path
        self.obstacle = None
        if plan.condition == "obstacle":
            self.obstacle = self.start + 0.5 * d - 0.03 * self.side + [0, 0, 0.02]
        # head camera above and behind the hand's start, swaying by a few mm
        self.eye = np.array([0.05, -0.30, 0.50])
        self.basis = _camera_basis(self.eye, np.array([0.05, 0.30, 0.05]))
        self.sway_hz, self.sway_m = 0.3 + 0.2 * rng.random(), 0.01
        self.t_gaze_obstacle = self.t_onset + 0.15 * plan.movement_s
        self.t_gaze = self.t_onset + plan.lag / 100 * plan.movement_s
        self.fix_offset = rng.normal(0, 4.0, 2)

    def phase(self, t: np.ndarray) -> np.ndarray:
        return np.clip((t - self.t_onset) / self.plan.movement_s, 0.0, 1.0)

    def hand(self, t: np.ndarray) -> np.ndarray:
        x = self.phase(t)
        s = betainc(*self.plan.beta, x)[:, None]
        p = self.start + (self.rest - self.start) * s
        if self.obstacle is not None:  # around the obstacle: 6 cm out, 3 cm up mid-way
            bump = np.sin(np.pi * s)
            p = p + 0.06 * bump * self.side + 0.03 * bump * np.array([0, 0, 1.0])
        return p

    def head(self, t: np.ndarray) -> np.ndarray:
        """Where the head camera is: the scene image moves with it."""
        w = 2 * np.pi * self.sway_hz * t
        return self.eye + self.sway_m * np.stack([np.sin(w), 0 * w, np.sin(0.7 * w)], 1)

    def image(self, t: np.ndarray, points: np.ndarray) -> np.ndarray:
        eye = self.head(t)
        c = np.einsum("nij,nj->ni", np.broadcast_to(self.basis, (len(t), 3, 3)),
                      points - eye)  # fmt: skip
        return np.stack([CAMERA["cx"] + CAMERA["fx"] * c[:, 0] / c[:, 2],
                         CAMERA["cy"] + CAMERA["fy"] * c[:, 1] / c[:, 2]], 1)  # fmt: skip

    def gaze_world(self, t: np.ndarray) -> np.ndarray:
        """The fixated point in the table frame: the hand's start, the obstacle, the target."""
        n = len(t)
        g = np.broadcast_to(self.start, (n, 3)).copy()
        if self.obstacle is not None:
            g = _saccade(t, self.t_gaze_obstacle, g, np.broadcast_to(self.obstacle, (n, 3)))
        landing = self.target + np.array([*(self.fix_offset / CAMERA["fx"] * 0.6), 0.0])
        t_start = self._saccade_start()
        return _saccade(t, t_start, g, np.broadcast_to(landing, (n, 3)))

    def _saccade_start(self) -> float:
        """Start of the target saccade such that the gaze enters the fixation radius at
        ``t_gaze`` (found on a 0.1 ms grid of the noise-free gaze)."""
        tt = np.arange(0.0, 0.045, 1e-4)
        a = self.obstacle if self.obstacle is not None else self.start
        landing = self.target + np.array([*(self.fix_offset / CAMERA["fx"] * 0.6), 0.0])
        path = a + (landing - a) * _smoothstep(tt / 0.045)[:, None]
        tq = np.full(len(tt), self.t_gaze)
        err = np.linalg.norm(
            self.image(tq, path) - self.image(tq, np.tile(self.target, (len(tt), 1))), axis=1
        )
        return self.t_gaze - tt[np.argmax(err < FIXATION_PX)]

    def hand_dof(self, t: np.ndarray) -> np.ndarray:
        x = self.phase(t)[:, None]
        opening = DOF_REST + (DOF_OPEN - DOF_REST) * _smoothstep(x / PEAK_APERTURE)
        closing = DOF_OPEN + (DOF_GRASP - DOF_OPEN) * _smoothstep(
            (x - PEAK_APERTURE) / (1 - PEAK_APERTURE)
        )
        return np.where(x <= PEAK_APERTURE, opening, closing)

    def joints(self, t: np.ndarray) -> np.ndarray:
        s = betainc(*self.plan.beta, self.phase(t))[:, None]
        return Q_REST + (Q_REACH - Q_REST) * s


def _calibration(rng: np.random.Generator) -> dict:
    gain = rng.uniform(-25, 25, (14, 9))
    for i in range(14):
        gain[i, min(i * 9 // 14, 8)] += 600.0
    return {"offset": rng.uniform(700, 900, 14).round(1).tolist(), "gain": gain.round(2).tolist()}


def _device_times(motion: _Motion, device: str, rng) -> np.ndarray:
    """Master times of a device's samples: its own rate on its own (drifting) clock."""
    _, drift = motion.plan.clocks[device]
    dt = 1.0 / RATE_HZ[device] / (1 + drift)
    return rng.uniform(0, dt) + np.arange(0.0, motion.t_end, dt)


def _to_device_ns(plan: TrialPlan, device: str, t_rec: np.ndarray) -> np.ndarray:
    offset, drift = plan.clocks.get(device, (0.0, 0.0))
    t_master = plan.session_start_s + t_rec
    return (np.round(t_master * (1 + drift) * 1e9) + round(offset * 1e9)).astype(np.int64)


def generate_trial(plan: TrialPlan) -> tuple[dict, dict]:
    """(streams, truth). ``streams``: ``topic -> list of (log_time ns, payload dict)`` and
    ``"metadata"``; ``truth``: the planted times (s from the onset) and lag."""
    rng = np.random.default_rng(plan.seed)
    m = _Motion(plan, rng)
    streams: dict[str, list] = {topic: [] for topic in TOPIC_SCHEMA}
    seq0 = {d: int(rng.integers(0, 100_000)) for d in RATE_HZ}

    t = _device_times(m, "stereo", rng)
    hand = m.hand(t) + rng.normal(0, 0.001, (len(t), 3))
    for k, (ns, h) in enumerate(zip(_to_device_ns(plan, "stereo", t), hand, strict=True)):
        streams["/stereo/points"].append((ns, {
            "seq": seq0["stereo"] + k, "hand": h.round(5).tolist(),
            "target": m.target.round(5).tolist(),
            "obstacle": None if m.obstacle is None else m.obstacle.round(5).tolist(),
        }))  # fmt: skip

    t = _device_times(m, "gaze", rng)
    n = len(t)
    gaze = m.image(t, m.gaze_world(t)) + rng.normal(0, 2.0, (n, 2))
    target_px = m.image(t, np.tile(m.target, (n, 1)))
    obstacle_px = None if m.obstacle is None else m.image(t, np.tile(m.obstacle, (n, 1)))
    blink = (t > m.t_cue - 0.9) & (t < m.t_cue - 0.75)  # seq counts on through the gap
    for k, ns in enumerate(_to_device_ns(plan, "gaze", t)):
        if blink[k]:
            continue
        streams["/gaze"].append((ns, {
            "seq": seq0["gaze"] + k, "gaze_px": gaze[k].round(2).tolist(),
            "target_px": target_px[k].round(2).tolist(),
            "obstacle_px": None if obstacle_px is None else obstacle_px[k].round(2).tolist(),
        }))  # fmt: skip

    t = _device_times(m, "imu", rng)
    q = m.joints(t) + rng.normal(0, 0.004, (len(t), 10))
    for k, ns in enumerate(_to_device_ns(plan, "imu", t)):
        streams["/imu/joints"].append((ns, {"seq": seq0["imu"] + k,
                                            "angles": q[k].round(5).tolist()}))  # fmt: skip

    calibration = _calibration(rng)
    t = _device_times(m, "glove", rng)
    counts = np.asarray(calibration["offset"]) + m.hand_dof(t) @ np.asarray(calibration["gain"]).T
    counts = np.clip(np.round(counts + rng.normal(0, 3.0, counts.shape)), 0, 4095).astype(int)
    for k, ns in enumerate(_to_device_ns(plan, "glove", t)):
        streams["/glove"].append((ns, {"seq": seq0["glove"] + k,
                                       "counts": counts[k].tolist()}))  # fmt: skip
    # devices resend: an exact duplicate of one message per stream
    for topic in ("/gaze", "/imu/joints", "/glove", "/stereo/points"):
        i = len(streams[topic]) // 3
        streams[topic].insert(i + 1, streams[topic][i])

    _sync(plan, m, rng, streams["/sync"])
    for name, t_ev in (("start_cue", m.t_cue), ("grasped", m.t_grasped)):
        ns = _to_device_ns(plan, "master", np.array([t_ev]))[0]
        streams["/events"].append((int(ns), {"event": name}))

    streams["metadata"] = {
        "recording": {
            "format": "reach-grasp-recording", "format_version": "1",
            "subject": plan.subject, "trial": str(plan.trial), "condition": plan.condition,
            "handedness": "right", "sync_t0_master_s": "0.0", "sync_period_s": "1.0",
            "writer": json.dumps("independent_writer"),
        },
        "glove_calibration": {"json": json.dumps(calibration)},
        "camera_intrinsics": {"json": json.dumps(CAMERA)},
    }  # fmt: skip
    truth = {
        "t_gaze": m.t_gaze - m.t_onset,
        "t_arm": m.t_arm - m.t_onset,
        "lag": plan.lag,
        "grasped": m.t_grasped - m.t_onset,
    }
    return streams, truth


def _sync(plan: TrialPlan, m: _Motion, rng, out: list) -> None:
    """One pulse a second from master 0; per device one pulse missing and one 15 ms late."""
    first = int(np.ceil(plan.session_start_s))
    pulses = np.arange(first, int(plan.session_start_s + m.t_end) + 1)
    for device in RATE_HZ:
        missing, late = rng.choice(len(pulses), 2, replace=False)
        t = pulses - plan.session_start_s
        t[late] += 0.015
        for i, ns in enumerate(_to_device_ns(plan, device, t)):
            if i != missing:
                out.append((int(ns), {"pulse": int(pulses[i]), "device": device}))
    out.sort(key=lambda item: item[0])


def write_mcap(streams: dict, path: Path, schemas: dict[str, bytes] | None = None) -> Path:
    """The trial as MCAP: schemas from the document, metadata first, messages by log time."""
    schemas = schemas or schema_texts()
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="independent_writer")
        for name, data in streams["metadata"].items():
            w.add_metadata(name, data)
        channel = {
            topic: w.register_channel(topic, "json", w.register_schema(name, "jsonschema",
                                                                       schemas[name]))
            for topic, name in TOPIC_SCHEMA.items()
        }  # fmt: skip
        messages = [(ns, topic, payload) for topic in TOPIC_SCHEMA
                    for ns, payload in streams[topic]]  # fmt: skip
        messages.sort(key=lambda m: m[0])  # stable: a topic keeps its own order
        for ns, topic, payload in messages:
            data = json.dumps(payload, separators=(",", ":")).encode()
            w.add_message(channel[topic], log_time=int(ns), data=data, publish_time=int(ns))
        w.finish()
    return path


CSV_COLUMNS = {
    "gaze.csv": ("/gaze", ["seq", "gaze_u", "gaze_v", "target_u", "target_v", "obstacle_u",
                           "obstacle_v"]),
    "imu.csv": ("/imu/joints", ["seq", *IMU_JOINTS]),
    "glove.csv": ("/glove", ["seq", *GLOVE_SENSORS]),
    "stereo.csv": ("/stereo/points", ["seq", "hand_x", "hand_y", "hand_z", "target_x",
                                      "target_y", "target_z", "obstacle_x", "obstacle_y",
                                      "obstacle_z"]),
    "sync.csv": ("/sync", ["pulse", "device"]),
    "events.csv": ("/events", ["event"]),
}  # fmt: skip


def _row(topic: str, p: dict) -> list:
    def cells(v, n):
        return [""] * n if v is None else list(v)

    if topic == "/gaze":
        return [p["seq"], *p["gaze_px"], *p["target_px"], *cells(p["obstacle_px"], 2)]
    if topic == "/stereo/points":
        return [p["seq"], *p["hand"], *p["target"], *cells(p["obstacle"], 3)]
    if topic == "/imu/joints":
        return [p["seq"], *p["angles"]]
    if topic == "/glove":
        return [p["seq"], *p["counts"]]
    if topic == "/sync":
        return [p["pulse"], p["device"]]
    return [p["event"]]


def write_csv(streams: dict, folder: Path) -> Path:
    """The trial in the CSV layout of ``pipeline import`` (times in integer ns)."""
    folder.mkdir(parents=True, exist_ok=True)
    meta = streams["metadata"]
    rec = meta["recording"]
    (folder / "recording.json").write_text(json.dumps({
        "subject": rec["subject"], "trial": int(rec["trial"]), "condition": rec["condition"],
        "handedness": rec["handedness"], "sync_t0_master_s": 0.0, "sync_period_s": 1.0,
        "camera_intrinsics": json.loads(meta["camera_intrinsics"]["json"]),
        "glove_calibration": json.loads(meta["glove_calibration"]["json"]),
    }, indent=1))  # fmt: skip
    for name, (topic, columns) in CSV_COLUMNS.items():
        with (folder / name).open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["t_ns", *columns])
            for ns, payload in streams[topic]:
                w.writerow([ns, *_row(topic, payload)])
    return folder


SUBJECT_LAGS = {"S01": 30.0, "S02": 45.0, "P03": 60.0}
"""Planted gaze-arm lag per subject (percent); +8 pp with an obstacle."""


def cohort_plans(subjects=("S01", "S02", "P03"), n_trials: int = 2, seed: int = 7):
    """Plans of a small cohort: every subject's own clocks, lag, speed and targets."""
    rng = np.random.default_rng(seed)
    plans = []
    for s_i, subject in enumerate(subjects):
        clocks = {
            "gaze": (float(rng.uniform(5, 50)), float(rng.uniform(-8e-5, 8e-5))),
            "imu": (1.7e9 + float(rng.uniform(0, 1e5)), float(rng.uniform(-8e-5, 8e-5))),
            "glove": (float(rng.uniform(-3, 3)), float(rng.uniform(-8e-5, 8e-5))),
            "stereo": (float(rng.uniform(0, 900)), float(rng.uniform(-8e-5, 8e-5))),
            "master": (0.0, 0.0),
        }
        for condition in ("free", "obstacle"):
            for trial in range(1, n_trials + 1):
                plans.append(TrialPlan(
                    subject=subject, trial=trial, condition=condition,
                    lag=SUBJECT_LAGS.get(subject, 45.0) + (8.0 if condition == "obstacle" else 0),
                    seed=int(rng.integers(2**31)),
                    session_start_s=120.0 + 40 * (s_i * 10 + trial) + rng.uniform(0, 0.9),
                    movement_s=float(rng.uniform(0.9, 1.2)) * (1.15 if condition == "obstacle"
                                                              else 1.0),
                    target=(float(rng.uniform(0.05, 0.15)), float(rng.uniform(0.28, 0.38)),
                            0.06),
                    clocks=clocks,
                ))  # fmt: skip
    return plans


def trial_name(plan: TrialPlan) -> str:
    return f"{plan.subject}_T{plan.trial:02d}_{plan.condition}"


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "independent")
    for plan in cohort_plans():
        streams, truth = generate_trial(plan)
        print(write_mcap(streams, out / f"{trial_name(plan)}.mcap"), json.dumps(truth))
