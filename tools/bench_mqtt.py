"""make bench's MQTT tables: a fleet of daemons against one local Mosquitto broker (docs/mqtt.md).

Each daemon plays a small looped recording (160x120 at 5 fps, motion counting on one line) at its recorded
rate with its own sensor_id; a paho-mqtt subscriber on ranged/# counts messages. Latency, frame to
subscriber, is the daemon's own frame-to-record time (`latency_ms` in the record) plus the record's way
from the daemon to the subscriber: one probe daemon also writes its records to a FIFO, read here as they are
written, and each record that arrives over MQTT is matched to its frame's line. CPU is from /proc (user +
system time over the run's wall time); "keeps up" means every daemon processed its frames at the recorded
rate with none dropped.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN_S = 20.0
WARMUP_S = 8.0
FPS = 5


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_s(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _recording(cache: Path) -> Path:
    out = cache / f"mqtt-crossing-160x120-{FPS}fps"
    video = out / "video.mkv"
    if not video.exists():
        subprocess.run([str(ROOT / ".venv" / "bin" / "rangecfg"), "synth", "crossing", "--size", "160x120", "--fps",
                        str(FPS), "-o", str(out)], check=True, capture_output=True)
    return video


def _config(tmp: Path, video: Path, sensor: str, port: int | None) -> Path:
    mqtt = f'[outputs.mqtt]\nbroker = "mqtt://127.0.0.1:{port}"\nsensor_id = "{sensor}"\n' if port else ""
    p = tmp / f"{sensor}.toml"
    p.write_text(f"""[camera]
source = "file:{video}"
[motion]
enabled = true
[[line]]
name = "middle"
from_px = [80, 0]
to_px = [80, 119]
{mqtt}""")
    return p


class _Broker:
    def __init__(self, tmp: Path) -> None:
        self.port = _free_port()
        conf = tmp / "mosquitto.conf"
        conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\npersistence false\nuser root\n"
                        "max_queued_messages 100000\n")
        self.proc = subprocess.Popen(["mosquitto", "-c", str(conf)], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)
        for _ in range(200):
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return
            time.sleep(0.02)
        raise SystemExit("bench: mosquitto did not listen")

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=10)


class _Subscriber:
    def __init__(self, port: int) -> None:
        import paho.mqtt.client as mqtt

        self.count = 0
        self.records: dict[tuple[str, int], float] = {}  # (sensor, frame) -> receive time (monotonic)
        self.last_frame: dict[str, int] = {}  # each sensor's newest record's frame
        self.lock = threading.Lock()
        self.client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="bench-subscriber")
        self.client.on_message = self._on
        self.client.on_connect = lambda c, *_: c.subscribe("ranged/#", qos=1)
        self.client.connect("127.0.0.1", port)
        self.client.loop_start()

    def _on(self, _c, _u, msg) -> None:
        now = time.monotonic()
        with self.lock:
            self.count += 1
            if msg.topic.endswith("/record"):
                sensor, frame = msg.topic.split("/")[1], json.loads(msg.payload)["frame"]
                self.last_frame[sensor] = max(frame, self.last_frame.get(sensor, -1))
                if sensor == "probe":
                    self.records[("probe", frame)] = now

    def snapshot(self) -> tuple[int, dict[str, int]]:
        with self.lock:
            return self.count, dict(self.last_frame)

    def close(self) -> None:
        self.client.loop_stop()
        self.client.disconnect()


def _probe_reader(fifo: Path, written: dict[int, tuple[float, float]], stop: threading.Event) -> None:
    """Reads the probe's records from its FIFO as they are written: frame -> (write time, latency_ms)."""
    with fifo.open("r", encoding="utf-8") as f:
        for line in f:
            r = json.loads(line)
            written[r["frame"]] = (time.monotonic(), r["latency_ms"])
            if stop.is_set():
                break


def _q(values: list[float], p: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(p * len(v)))] if v else float("nan")


def fleet_row(build: Path, video: Path, tmp: Path, n: int) -> str:
    broker = _Broker(tmp)
    sub = _Subscriber(broker.port)
    fifo = tmp / f"probe-{n}.fifo"
    os.mkfifo(fifo)
    written: dict[int, tuple[float, float]] = {}
    stop = threading.Event()
    reader = threading.Thread(target=_probe_reader, args=(fifo, written, stop), daemon=True)
    reader.start()
    procs, summaries = [], []
    for k in range(n):
        sensor = "probe" if k == 0 else f"s{k:03d}"
        summary = tmp / f"{sensor}-{n}.json"
        summaries.append(summary)
        args = [str(build / "ranged"), "-c", str(_config(tmp, video, sensor, broker.port)), "--loop",
                "--summary-json", str(summary)] + (["--jsonl", str(fifo)] if k == 0 else [])
        procs.append(subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    # Start-up (N daemons loading OpenCV at once) is not the steady state: measured from WARMUP_S on.
    time.sleep(WARMUP_S)
    t0 = time.monotonic()
    count0, frames0 = sub.snapshot()
    cpu0 = sum(_cpu_s(p.pid) for p in procs), _cpu_s(broker.proc.pid)
    time.sleep(RUN_S)  # a benchmark's run length, not a test's wait
    wall = time.monotonic() - t0
    count1, frames1 = sub.snapshot()
    daemon_cpu = sum(_cpu_s(p.pid) for p in procs) - cpu0[0]
    broker_cpu = _cpu_s(broker.proc.pid) - cpu0[1]
    messages = count1 - count0
    # The recording loops, so a frame number may start again: a sensor's rate is taken where it rose.
    rates = [(frames1[s] - frames0[s]) / wall for s in frames1 if s in frames0 and frames1[s] > frames0[s]]
    for p in procs:
        p.terminate()
    for p in procs:
        p.wait(timeout=30)
    stop.set()
    sub.close()
    broker.stop()
    dropped = sum(json.loads(s.read_text()).get("frames_dropped", 0) for s in summaries)
    # Keeps up: every sensor reported, each at the recorded rate, no frame dropped. A sensor's frame is seen
    # once a record interval (1 s), so its rate is known to within a record interval's frames over the run.
    slowest = min(rates) if rates else 0.0
    tolerance_fps = (FPS * 1.0 + 1) / RUN_S
    keeps_up = len(rates) == n and slowest >= FPS - tolerance_fps and dropped == 0
    lat = [(sub.records[("probe", f)] - w) * 1000 + latency_ms for f, (w, latency_ms) in written.items()
           if ("probe", f) in sub.records]
    return (f"| {n} | {messages / wall:.0f} | {100 * broker_cpu / wall:.1f} | {100 * daemon_cpu / wall:.1f} | "
            f"{_q(lat, 0.5):.1f} | {_q(lat, 0.99):.1f} | {len(lat)} | {'yes' if keeps_up else 'no'} "
            f"(slowest {slowest:.2f} fps of {FPS}; {len(rates)} of {n} sensors seen; {dropped} dropped) |")


def loop_row(build: Path, video: Path, tmp: Path, with_mqtt: bool) -> str:
    broker = _Broker(tmp) if with_mqtt else None
    summary = tmp / f"loop-{with_mqtt}.json"
    cfg = _config(tmp, video, "loop", broker.port if broker else None)
    cmd = (["taskset", "-c", "0"] if shutil.which("taskset") else []) + [
        str(build / "ranged"), "-c", str(cfg), "--fast", "--loop", "--frames", "3000", "--summary-json", str(summary)]
    subprocess.run(cmd, check=True, capture_output=True)
    if broker:
        broker.stop()
    j = json.loads(summary.read_text())
    p = j.get("processing_ms", {})
    nan = float("nan")
    return f"| {'on' if with_mqtt else 'off'} | {p.get('median', nan):.3f} | {p.get('p99', nan):.3f} |"


def mqtt_tables(build: Path, cache: Path) -> list[str]:
    if not shutil.which("mosquitto"):
        return ["(skipped: needs Debian's mosquitto)"]
    video = _recording(cache)
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        rows = [f"Fleet: N daemons at {FPS} fps (160x120, motion counting), each its own sensor_id, one broker, "
                f"measured for {RUN_S:.0f} s after {WARMUP_S:.0f} s of start-up; latency = frame to subscriber "
                "(record_interval_s 1.0, on change)\n",
                "| daemons | messages/s at the subscriber | broker CPU % | daemons' CPU % (sum) | latency median ms "
                "| latency p99 ms | records matched | keeps up |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for n in (20, 40, 80):
            rows.append(fleet_row(build, video, tmp, n))
        rows += ["", "Frame loop (process + publish to every output) per frame, one core, 3000 frames as fast as "
                 "possible, MQTT off and on (the broker on loopback):\n",
                 "| MQTT | frame loop median ms | p99 ms |", "| --- | --- | --- |",
                 loop_row(build, video, tmp, False), loop_row(build, video, tmp, True)]
    return rows


if __name__ == "__main__":
    import sys

    print("\n".join(mqtt_tables(ROOT / "build", Path(tempfile.gettempdir()) / "ranged-bench")))
    sys.exit(0)
