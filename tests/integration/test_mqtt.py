"""[outputs.mqtt] against a real broker: Debian's mosquitto on loopback, with password authentication and TLS
(certificates made here with openssl), and a real subscriber (paho-mqtt) that checks the topics of docs/mqtt.md
against the daemon's own JSON records of the same frames."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import paho.mqtt.client as mqtt
import pytest

from conftest import hallway_config, mono_config
from ranged_test import (
    DEADLINE_S,
    free_port,
    read_jsonl,
    read_jsonl_so_far,
    run_ranged,
    start_ranged,
    wait_for,
    wait_for_text,
)

USER, PASSWORD = "sensor", "s3cret-pass"

pytestmark = pytest.mark.skipif(shutil.which("mosquitto") is None, reason="needs Debian's mosquitto (make deps)")


def make_certs(d: Path) -> dict[str, Path]:
    """A CA and a broker certificate for 127.0.0.1 and localhost, as a site's own PKI would issue them."""
    d.mkdir(parents=True)
    ca_key, ca, key, csr, cert = d / "ca.key", d / "ca.pem", d / "server.key", d / "server.csr", d / "server.pem"
    ext = d / "ext.cnf"
    ext.write_text("subjectAltName = IP:127.0.0.1, DNS:localhost\n")

    def run(*args: str) -> None:
        subprocess.run(["openssl", *args], check=True, capture_output=True)

    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(ca_key), "-out", str(ca), "-days", "2",
        "-subj", "/CN=ranged test CA")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key), "-out", str(csr), "-subj", "/CN=127.0.0.1")
    run("x509", "-req", "-in", str(csr), "-CA", str(ca), "-CAkey", str(ca_key), "-CAcreateserial", "-out", str(cert),
        "-days", "2", "-extfile", str(ext))
    # A client certificate for the sensor, from the same CA.
    ckey, ccsr, ccert = d / "client.key", d / "client.csr", d / "client.pem"
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", str(ckey), "-out", str(ccsr), "-subj", "/CN=sensor")
    run("x509", "-req", "-in", str(ccsr), "-CA", str(ca), "-CAkey", str(ca_key), "-CAcreateserial", "-out", str(ccert),
        "-days", "2")
    return {"ca": ca, "cert": cert, "key": key, "client_cert": ccert, "client_key": ckey}


@dataclass
class Broker:
    folder: Path
    port: int = field(default_factory=free_port)
    tls_port: int = field(default_factory=free_port)
    mtls_port: int = field(default_factory=free_port)  # TLS that requires a client certificate
    proc: subprocess.Popen | None = None

    def __post_init__(self) -> None:
        self.certs = make_certs(self.folder / "certs")
        self.passwd = self.folder / "passwd"
        subprocess.run(["mosquitto_passwd", "-b", "-c", str(self.passwd), USER, PASSWORD], check=True,
                       capture_output=True)
        self.passwd.chmod(0o644)
        self.conf = self.folder / "mosquitto.conf"
        self.conf.write_text(f"""per_listener_settings false
allow_anonymous false
password_file {self.passwd}
persistence false
# run as whoever started it (the tests run as root and keep their files in a private folder)
user root
log_dest stderr
log_type error
log_type warning
log_type notice
listener {self.port} 127.0.0.1
listener {self.tls_port} 127.0.0.1
cafile {self.certs['ca']}
certfile {self.certs['cert']}
keyfile {self.certs['key']}
listener {self.mtls_port} 127.0.0.1
cafile {self.certs['ca']}
certfile {self.certs['cert']}
keyfile {self.certs['key']}
require_certificate true
""")
        self.start()

    def start(self) -> None:
        self.log = (self.folder / "broker.log").open("a")
        self.proc = subprocess.Popen(["mosquitto", "-c", str(self.conf)], stdout=self.log, stderr=self.log)
        wait_for(self.listening, 20, "mosquitto listening", self.proc)

    def listening(self) -> bool:
        import socket

        with socket.socket() as s:
            return s.connect_ex(("127.0.0.1", self.port)) == 0

    def stop(self) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=10)
        self.log.close()

    def kill(self) -> None:
        """As a broker dies: no goodbye to its clients."""
        assert self.proc is not None
        self.proc.kill()
        self.proc.wait(timeout=10)
        self.log.close()


@pytest.fixture
def broker(tmp_path: Path) -> Iterator[Broker]:
    b = Broker(tmp_path / "broker")
    yield b
    b.stop()


class Subscriber:
    """A paho-mqtt client on ranged/#: every message kept in order, retained ones marked."""

    def __init__(self, broker: Broker, topics: str = "ranged/#", wait_subscribed: bool = False) -> None:
        self.messages: list[tuple[str, str, bool]] = []
        self.lock = threading.Lock()
        subscribed = threading.Event()
        self.client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"test-{time.monotonic_ns()}")
        self.client.username_pw_set(USER, PASSWORD)
        self.client.on_message = self._on_message
        self.client.on_connect = lambda c, *_: c.subscribe(topics, qos=1)
        self.client.on_subscribe = lambda *_: subscribed.set()
        self.client.connect("127.0.0.1", broker.port)
        self.client.loop_start()
        if wait_subscribed:
            assert subscribed.wait(20), "the subscription was not acknowledged"

    def _on_message(self, _c, _u, msg) -> None:
        with self.lock:
            self.messages.append((msg.topic, msg.payload.decode(), bool(msg.retain)))

    def on(self, topic: str) -> list[str]:
        with self.lock:
            return [p for t, p, _ in self.messages if t == topic]

    def wait(self, topic: str, predicate=lambda p: True, what: str = "", proc=None) -> str:
        return wait_for(lambda: next((p for p in self.on(topic) if predicate(p)), None), DEADLINE_S,
                        what or f"a message on {topic}", proc)

    def publish(self, topic: str, payload: str) -> None:
        self.client.publish(topic, payload, qos=1).wait_for_publish(10)

    def close(self) -> None:
        self.client.loop_stop()
        self.client.disconnect()


def hallway(tmp: Path, mqtt_toml: str) -> tuple[Path, Path]:
    """The real hallway recording with an [outputs.mqtt] table; the config and where its records go."""
    return hallway_config(tmp / "ranged.toml", f"[outputs.mqtt]\n{mqtt_toml}"), tmp / "records.jsonl"


def secret(tmp: Path, text: str) -> Path:
    p = tmp / "mqtt-password"
    p.write_text(text + "\n")
    p.chmod(0o600)
    return p


def test_the_topics_carry_the_records_faults_counts_and_events_over_tls(broker: Broker, tmp_path: Path) -> None:
    sub = Subscriber(broker)
    cfg, jsonl = hallway(tmp_path, f"""broker = "mqtts://127.0.0.1:{broker.tls_port}"
sensor_id = "hall-1"
username = "{USER}"
password_file = "{secret(tmp_path, PASSWORD)}"
ca_file = "{broker.certs['ca']}"
record_interval_s = 0.5
""")
    err = tmp_path / "stderr"
    proc = start_ranged(["-c", str(cfg), "--jsonl", str(jsonl)], err)
    assert proc.wait(timeout=DEADLINE_S) == 0, err.read_text()
    log = err.read_text()
    assert "mqtt: connected to mqtts://127.0.0.1" in log, log
    sub.wait("ranged/hall-1/state", lambda p: p == "offline", "state offline after the recording's end")
    # The broker sent what came before offline first, on one connection: the subscriber has it all now.
    records = {r["frame"]: r for r in read_jsonl(jsonl)}
    published = [json.loads(p) for p in sub.on("ranged/hall-1/record")]
    assert published, "no record published"
    # Each published record is the JSON record of its frame, word for word.
    for rec in published:
        assert rec == records[rec["frame"]]
    # On change and every 0.5 s, not a message a frame: 485 frames at 25 fps.
    assert len(published) < len(records) / 2, len(published)
    assert sub.on("ranged/hall-1/state")[0] == "online"
    # Every crossing the record counted is an event, in order, with the line's name.
    expected = [{"line": "middle", **{k: e[k] for k in ("dir", "track", "frame")}}
                for r in records.values() for e in r.get("events", [])]
    got = [{k: e[k] for k in ("line", "dir", "track", "frame")}
           for e in map(json.loads, sub.on("ranged/hall-1/events"))]
    assert got == expected and expected, (got, expected)
    last = records[max(records)]["lines"]
    counts = json.loads(sub.on("ranged/hall-1/counts")[-1])
    assert counts["lines"] == last
    faults = json.loads(sub.on("ranged/hall-1/faults")[-1])
    assert faults["faults"] == records[max(records)]["faults"]
    config = json.loads(sub.on("ranged/hall-1/config")[0])
    assert config["line"][0]["name"] == "middle" and config["outputs"]["mqtt"]["sensor_id"] == "hall-1"
    sub.close()
    # Retained for a subscriber that comes later: the state, the config, the faults and counts.
    late = Subscriber(broker)
    late.wait("ranged/hall-1/counts")
    late.wait("ranged/hall-1/config")
    assert late.wait("ranged/hall-1/state") == "offline"
    late.close()


def test_a_client_certificate_is_presented_where_the_broker_requires_one(broker: Broker, tmp_path: Path) -> None:
    for with_cert in (True, False):
        folder = tmp_path / f"cert-{with_cert}"
        folder.mkdir()
        cert = f"""cert_file = "{broker.certs['client_cert']}"
key_file = "{broker.certs['client_key']}"
""" if with_cert else ""
        cfg, jsonl = hallway(folder, f"""broker = "mqtts://127.0.0.1:{broker.mtls_port}"
sensor_id = "mtls"
username = "{USER}"
password_file = "{secret(folder, PASSWORD)}"
ca_file = "{broker.certs['ca']}"
{cert}""")
        sub = Subscriber(broker, "ranged/mtls/state", wait_subscribed=True)
        r = run_ranged(["-c", str(cfg), "--frames", "50", "--jsonl", str(jsonl)])
        assert r.returncode == 0, r.stderr
        assert len(read_jsonl(jsonl)) == 50  # with or without the broker, every frame
        if with_cert:
            assert "mqtt: connected to mqtts://" in r.stderr, r.stderr
            assert sub.wait("ranged/mtls/state", lambda p: p == "online", "state online over mutual TLS")
        else:
            # Refused in the TLS handshake: said once, retried, and never online.
            assert "mqtt: connected" not in r.stderr, r.stderr
            said = [x for x in r.stderr.splitlines() if "mqtt: mqtts://127.0.0.1" in x]
            assert said and len(said) == len(set(said)), r.stderr  # each reason once, however they alternate
            assert "does the broker require a client certificate" in said[0], said
            assert "online" not in sub.on("ranged/mtls/state")  # only the last run's retained offline
        sub.close()


def test_the_last_will_says_offline_when_the_sensor_dies(broker: Broker, tmp_path: Path) -> None:
    cfg, jsonl = hallway(tmp_path, f"""broker = "mqtt://127.0.0.1:{broker.port}"
sensor_id = "dies"
username = "{USER}"
password_file = "{secret(tmp_path, PASSWORD)}"
keepalive_s = 5
""")
    sub = Subscriber(broker, "ranged/dies/state")
    err = tmp_path / "stderr"
    proc = start_ranged(["-c", str(cfg), "--loop", "--jsonl", str(jsonl)], err)
    sub.wait("ranged/dies/state", lambda p: p == "online", "state online", proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    # The broker closes the dead connection (the socket's end, or 1.5 keepalives) and publishes the will.
    sub.wait("ranged/dies/state", lambda p: p == "offline", "the last will: state offline")
    sub.close()


def test_a_broker_restart_loses_no_count_and_stalls_no_frame(broker: Broker, tmp_path: Path) -> None:
    cfg, jsonl = hallway(tmp_path, f"""broker = "mqtt://127.0.0.1:{broker.port}"
sensor_id = "restart"
username = "{USER}"
password_file = "{secret(tmp_path, PASSWORD)}"
""")
    err = tmp_path / "stderr"
    proc = start_ranged(["-c", str(cfg), "--loop", "--jsonl", str(jsonl)], err)
    try:
        wait_for_text(err, "mqtt: connected", proc=proc)
        broker.kill()
        at_kill = len(read_jsonl_so_far(jsonl))
        wait_for_text(err, "connection lost", proc=proc)

        def outage_events() -> list[dict]:
            return [e for r in read_jsonl_so_far(jsonl)[at_kill:] for e in r.get("events", [])]

        # The frame loop goes on with the broker gone, and people go on crossing: wait for a crossing counted
        # in the outage (the recording loops, one crossing each way per 19 s).
        wait_for(lambda: len(read_jsonl_so_far(jsonl)) >= at_kill + 100 and outage_events(), DEADLINE_S,
                 "100 frames and a crossing with the broker gone", proc)
        missed = outage_events()
        broker.start()  # a broker without persistence: every retained message is gone
        # Subscribed before the daemon's next attempt (its backoff has grown to seconds by now).
        sub = Subscriber(broker, "ranged/restart/#", wait_subscribed=True)
        wait_for_text(err, "mqtt: connected", proc=proc, count=2)
        # Retained again at once: the state, and the counts the daemon has now, cumulative since its start.
        assert sub.wait("ranged/restart/state") == "online"
        counts = json.loads(sub.wait("ranged/restart/counts", what="the counts republished after the restart"))
        seen = {r["frame"]: r["lines"] for r in read_jsonl_so_far(jsonl)}
        assert counts["lines"] == seen[counts["frame"]]
        # The crossings counted while the broker was away were kept and sent once it was back.
        key = [(e["dir"], e["track"], e["frame"]) for e in missed]
        got = wait_for(lambda: [k for k in ((e["dir"], e["track"], e["frame"]) for e in
                                            map(json.loads, sub.on("ranged/restart/events"))) if k in key] or None,
                       DEADLINE_S, "the outage's crossings published after the restart", proc)
        assert got[:len(key)] == key
        sub.close()
    finally:
        proc.terminate()
        assert proc.wait(timeout=30) == 0


def test_wrong_credentials_are_said_once_retried_and_a_fault_only_when_required(broker: Broker,
                                                                                tmp_path: Path) -> None:
    for required in (False, True):
        folder = tmp_path / f"required-{required}"
        folder.mkdir()
        cfg, jsonl = hallway(folder, f"""broker = "mqtt://127.0.0.1:{broker.port}"
username = "{USER}"
password_file = "{secret(folder, 'wrong')}"
required = {str(required).lower()}
""")
        # At the recorded rate: 6 s, time for the backoff (0.5 s doubling) to try again several times.
        r = run_ranged(["-c", str(cfg), "--frames", "150", "--jsonl", str(jsonl)])
        assert r.returncode == 0, r.stderr
        assert r.stderr.count("error: mqtt: ") == 1, r.stderr  # said once, not once per attempt
        assert "(Connection Refused: not authorised): check username and password_file" in r.stderr, r.stderr
        attempts = (broker.folder / "broker.log").read_text().count("disconnected, not authorised")
        assert attempts >= 3 * (1 + required), f"{attempts} attempts"  # the log holds both runs
        recs = read_jsonl(jsonl)
        assert len(recs) == 150
        failed = [x for x in recs if "sink_failed" in x["faults"]]
        if required:
            assert len(failed) == len(recs), "a required broker that refuses us is a fault on every frame"
            assert "mqtt" in failed[-1]["fault_causes"]["sink_failed"]
        else:
            assert not failed


def saved_zones(state: Path) -> list[tuple[float, str]]:
    f = state / "settings.json"
    return [(z["distance_m"], z["origin"]) for z in json.loads(f.read_text())["zones"]] if f.exists() else []


def test_commands_take_the_checked_path_only_with_write_enable(broker: Broker, approach_short: dict,
                                                              tmp_path: Path) -> None:
    for enabled in (False, True):
        folder = tmp_path / f"write-{enabled}"
        folder.mkdir()
        state = folder / "state"
        cfg = mono_config(folder, approach_short["source"], approach_short["calibration"], extra=f"""
[state]
path = "{state}"
[outputs.mqtt]
broker = "mqtt://127.0.0.1:{broker.port}"
sensor_id = "cmd"
username = "{USER}"
password_file = "{secret(folder, PASSWORD)}"
write_enable = {str(enabled).lower()}
""")
        sub = Subscriber(broker, "ranged/cmd/#")
        err = folder / "stderr"
        proc = start_ranged(["-c", str(cfg), "--loop"], err)
        try:
            sub.wait("ranged/cmd/state", lambda p: p == "online", "state online", proc)
            sub.publish("ranged/cmd/cmd/zone/stop", json.dumps({"distance_m": 0.6, "id": 7}))
            reply = json.loads(sub.wait("ranged/cmd/reply", what="the reply to the zone command", proc=proc))
            assert reply["id"] == 7 and reply["command"] == "zone/stop"
            if not enabled:
                assert reply == {"command": "zone/stop", "ok": False, "id": 7,
                                 "error": "writes are disabled: [outputs.mqtt] write_enable = false"}
                assert "refused: writes are disabled" in err.read_text()
                assert not (state / "settings.json").exists() or \
                    json.loads((state / "settings.json").read_text())["zones"] == []
                continue
            assert reply["ok"], reply
            # The override, with its origin, in the one place overrides are kept; the config topic follows.
            wait_for(lambda s=state: saved_zones(s) == [(0.6, "mqtt")], DEADLINE_S, "the override saved", proc)
            sub.wait("ranged/cmd/config", lambda p: json.loads(p)["zone"][0]["distance_m"] == 0.6,
                     "the effective config republished", proc)
            # Bad commands are answered, not applied.
            for topic, payload, error in [
                ("ranged/cmd/cmd/zone/stop", '{"distance_m": 99}', "distance_m"),
                ("ranged/cmd/cmd/zone/nope", '{"distance_m": 1}', 'no zone is named "nope"'),
                ("ranged/cmd/cmd/zone/stop", "not json", "must be a JSON object"),
                ("ranged/cmd/cmd/launch", "{}", "unknown command"),
            ]:
                before = len(sub.on("ranged/cmd/reply"))
                sub.publish(topic, payload)
                wait_for(lambda b=before, c=sub: len(c.on("ranged/cmd/reply")) > b, DEADLINE_S, f"a reply to {topic}",
                         proc)
                r = json.loads(sub.on("ranged/cmd/reply")[before])
                assert not r["ok"] and error in r["error"], r
        finally:
            sub.close()
            proc.terminate()
            assert proc.wait(timeout=30) == 0, err.read_text()


@pytest.fixture
def approach_short(recordings) -> dict:
    return recordings("approach", frames=60)


@pytest.mark.parametrize(("toml", "key", "message"), [
    ('broker = "tcp://127.0.0.1:1883"', "outputs.mqtt.broker", "expected a URI starting with"),
    ('broker = "mqtt://127.0.0.1:99999"', "outputs.mqtt.broker", "with a port of 1 to 65535"),
    ('broker = "mqtt://user@host"', "outputs.mqtt.broker", "no path, user or query"),
    ('broker = "mqtt://h"\nsensor_id = "a/b"', "outputs.mqtt.sensor_id", "must be letters, digits"),
    ('broker = "mqtt://h"\npassword_file = "/p"', "outputs.mqtt.password_file", "password_file needs username"),
    ('broker = "mqtt://h"\nca_file = "/c"', "outputs.mqtt.ca_file", "TLS files need an mqtts:// broker"),
    ('broker = "mqtts://h"\ncert_file = "/c"', "outputs.mqtt.cert_file", "cert_file needs key_file"),
])
def test_a_bad_mqtt_table_is_refused_at_start_naming_the_key(tmp_path: Path, toml: str, key: str,
                                                            message: str) -> None:
    from ranged_test import ROOT

    cfg, _ = hallway(tmp_path, toml)
    r = run_ranged(["--check-config", "-c", str(cfg)])
    assert r.returncode == 2 and f": {key}: " in r.stdout and message in r.stdout, r.stdout
    # rangecfg gives the same verdict, line for line.
    rc = subprocess.run([str(ROOT / ".venv" / "bin" / "rangecfg"), "config", "check", str(cfg)], capture_output=True,
                        text=True, check=False)
    assert rc.returncode == 2 and sorted(rc.stdout.splitlines()) == sorted(r.stdout.splitlines()), (rc.stdout, r.stdout)


def test_a_password_file_that_cannot_be_read_is_refused_at_start(tmp_path: Path) -> None:
    cfg, _ = hallway(tmp_path, f'broker = "mqtt://127.0.0.1:1"\nusername = "u"\npassword_file = "{tmp_path}/none"')
    r = run_ranged(["-c", str(cfg), "--frames", "3"])
    assert r.returncode == 2 and f"{tmp_path}/none: cannot read the MQTT password file" in r.stderr, r.stderr


def test_home_assistant_discovery_describes_entities_that_read_the_topics(broker: Broker, approach_short: dict,
                                                                         tmp_path: Path) -> None:
    """A Home Assistant-style subscriber: it finds the device through discovery, and each entity's template,
    rendered with Jinja2 as Home Assistant renders it, gives the value the sensor's own record has."""
    import jinja2

    cfg = mono_config(tmp_path, approach_short["source"], approach_short["calibration"], extra=f"""
[motion]
enabled = true
[[line]]
name = "door"
from_px = [0, 240]
to_px = [639, 240]
[outputs.mqtt]
broker = "mqtt://127.0.0.1:{broker.port}"
sensor_id = "ha"
username = "{USER}"
password_file = "{secret(tmp_path, PASSWORD)}"
discovery = true
""")
    sub = Subscriber(broker, "#")
    err = tmp_path / "stderr"
    proc = start_ranged(["-c", str(cfg)], err)
    assert proc.wait(timeout=DEADLINE_S) == 0, err.read_text()
    sub.wait("ranged/ha/state", lambda p: p == "offline", "state offline at the end")
    prefix = "homeassistant/"
    found = {t: json.loads(p) for t, p, _ in sub.messages if t.startswith(prefix) and t.endswith("/config")}
    assert sorted(found) == sorted(f"{prefix}{c}/ha/{o}/config" for c, o in [
        ("sensor", "nearest"), ("binary_sensor", "fault"), ("binary_sensor", "zone_stop"),
        ("sensor", "line_door_in"), ("sensor", "line_door_out")]), sorted(found)
    env = jinja2.Environment()
    last = {t: p for t, p, _ in sub.messages}  # the last payload of each topic: what Home Assistant shows
    record = json.loads(last["ranged/ha/record"])
    counts = json.loads(last["ranged/ha/counts"])
    expected = {
        "nearest": str(record["nearest_m"]) if record["nearest_m"] is not None else "unknown",
        "fault": "ON" if record["faults"] else "OFF",
        "zone_stop": "ON" if record["zones"][0]["alarm"] else "OFF",
        "line_door_in": str(counts["lines"][0]["in"]),
        "line_door_out": str(counts["lines"][0]["out"]),
    }
    for topic, body in found.items():
        obj = topic.split("/")[3]
        assert body["availability_topic"] == "ranged/ha/state" and body["device"]["identifiers"] == ["ranged_ha"]
        value_json = json.loads(last[body["state_topic"]])
        rendered = env.from_string(body["value_template"]).render(value_json=value_json).strip()
        assert rendered == expected[obj], (obj, rendered, expected[obj])
    sub.close()


def test_rangecfg_monitor_watches_a_fleet_on_one_broker(broker: Broker, tmp_path: Path) -> None:
    from ranged_test import ROOT

    pw = secret(tmp_path, PASSWORD)
    procs = []
    for sid in ("east", "west"):
        folder = tmp_path / sid
        folder.mkdir()
        cfg, jsonl = hallway(folder, f"""broker = "mqtt://127.0.0.1:{broker.port}"
sensor_id = "{sid}"
username = "{USER}"
password_file = "{pw}"
""")
        procs.append(start_ranged(["-c", str(cfg), "--loop", "--jsonl", str(jsonl)], folder / "stderr"))
    monitor = [str(ROOT / ".venv" / "bin" / "rangecfg"), "monitor", "--mqtt", f"mqtt://127.0.0.1:{broker.port}",
               "--username", USER, "--password-file", str(pw)]
    try:
        def both_online() -> dict | None:
            r = subprocess.run([*monitor, "--json", "--seconds", "3"], capture_output=True, text=True, timeout=60,
                               check=False)
            assert "Traceback" not in r.stderr, r.stderr
            rows = {}
            for line in r.stdout.splitlines():
                row = json.loads(line)
                rows[row["sensor_id"]] = row
            ok = {k for k, v in rows.items() if v["state"] == "online" and v["frame"] is not None}
            return rows if ok >= {"east", "west"} else None

        rows = wait_for(both_online, DEADLINE_S, "both sensors online in the fleet monitor")
        assert rows["east"]["counts"].keys() == {"middle"} and rows["east"]["faults"] == []
        # The table for a person: a line per sensor.
        table = subprocess.run([*monitor, "--seconds", "2"], capture_output=True, text=True, timeout=60, check=False,
                               env={**os.environ, "COLUMNS": "160"})
        assert table.returncode == 0 and "east" in table.stdout and "west" in table.stdout, table.stdout + table.stderr
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=30)
    # Retained: after the sensors stopped, the monitor shows them offline.
    r = subprocess.run([*monitor, "--json", "--seconds", "2"], capture_output=True, text=True, timeout=60, check=False)
    states = {json.loads(x)["sensor_id"]: json.loads(x)["state"] for x in r.stdout.splitlines()}
    assert states == {"east": "offline", "west": "offline"}, r.stdout
    # Wrong credentials: one line, exit 1, no traceback.
    bad = secret(tmp_path / "east", "nope")
    r = subprocess.run([*monitor[:4], "--username", USER, "--password-file", str(bad), "--seconds", "5"],
                       capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 1 and r.stderr.startswith("rangecfg: --mqtt: the broker refused") and \
        "Traceback" not in r.stderr, r.stderr
