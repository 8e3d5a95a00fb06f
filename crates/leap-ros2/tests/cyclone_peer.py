"""A ROS 2 peer built on Eclipse Cyclone DDS (the `cyclonedds` Python package), not on
RustDDS: the independent end of tests/cyclone_interop.rs.

It speaks ROS 2 on the wire the way rmw_cyclonedds_cpp does: DDS topics `rt/<fully
qualified name>`, types `pkg::msg::dds_::Type_`, services as `rq/<name>Request` and
`rr/<name>Reply` with the 16-byte request header {client id (uint64), sequence number
(int64)} before the payload, and the QoS rclcpp nodes use (tf2: /tf reliable volatile
keep-last 100, /tf_static reliable transient-local keep-last 1; sensor data best effort
keep-last 5; services reliable keep-last 10).

Input (argv[1], JSON from the Rust test): the static transform, the per-sample dynamic
transforms, servo angles and reference wrenches, phase sizes. Output (argv[2], JSON):
every wrench received on /leap/wrench with the stamp it carried, the service reply, the
result topic text and the publish-to-receive latencies. The Rust side checks the numbers.

With `"mode": "wrist"` in the spec it drives the node's wrist mode instead
(`main_wrist`): per sample a TFMessage of several edges (the AprilTag detection and the
arm's world -> wrist_base), the JointState messages due before it (six servos) and the F/T
reference; phases of plain samples and of Trigger calls on named services (the F/T
adaptation, a payload's adaptation), copying the node's weights file after each reply.
"""

import json
import sys
import time
from dataclasses import dataclass, field

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, int64, sequence, uint8, uint32, uint64
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped]


@dataclass
class Wrench(IdlStruct, typename="geometry_msgs::msg::dds_::Wrench_"):
    force: Vector3
    torque: Vector3


@dataclass
class WrenchStamped(IdlStruct, typename="geometry_msgs::msg::dds_::WrenchStamped_"):
    header: Header
    wrench: Wrench


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str


# rmw_cyclonedds_cpp writes its request header {uint64 guid; int64 seq} in front of the
# message, so on the wire a request is this struct.
@dataclass
class TriggerRequest(IdlStruct, typename="std_srvs::srv::dds_::Trigger_Request_"):
    client_guid: uint64
    sequence_number: int64
    structure_needs_at_least_one_member: uint8


@dataclass
class TriggerResponse(IdlStruct, typename="std_srvs::srv::dds_::Trigger_Response_"):
    client_guid: uint64
    sequence_number: int64
    success: bool
    message: str


# rmw_cyclonedds_cpp sends XCDR1 ("classic" CDR), as every ROS 2 RMW does.
XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)


def qos_tf():
    return Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.Durability.Volatile,
               Policy.History.KeepLast(100), XCDR1)


def qos_tf_static():
    return Qos(Policy.Reliability.Reliable(duration(milliseconds=100)),
               Policy.Durability.TransientLocal, Policy.History.KeepLast(1), XCDR1)


def qos_sensor(depth=5):
    return Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile,
               Policy.History.KeepLast(depth), XCDR1)


def qos_reliable(depth=10):
    return Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.Durability.Volatile,
               Policy.History.KeepLast(depth), XCDR1)


def stamp(ns):
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def transform(parent, child, ns, t):
    tr, q = t[:3], t[3:]
    return TransformStamped(
        header=Header(stamp=stamp(ns), frame_id=parent), child_frame_id=child,
        transform=Transform(translation=Vector3(*tr), rotation=Quaternion(*q)))


def main():
    spec = json.load(open(sys.argv[1]))
    out_path = sys.argv[2]
    dp = DomainParticipant(0)
    topic = lambda name, ty: Topic(dp, name, ty)
    t_tf = topic("rt/tf", TFMessage)
    t_tf_static = topic("rt/tf_static", TFMessage)
    t_ft = topic("rt/ft_sensor/wrench", WrenchStamped)
    t_js = topic("rt/joint_states", JointState)
    t_out = topic("rt/leap/wrench", WrenchStamped)
    t_res = topic("rt/leap/adaptation_result", String)
    t_rq = topic("rq/leap/adaptRequest", TriggerRequest)
    t_rr = topic("rr/leap/adaptReply", TriggerResponse)
    w_static = DataWriter(dp, t_tf_static, qos=qos_tf_static())
    w_tf = DataWriter(dp, t_tf, qos=qos_tf())
    w_ft = DataWriter(dp, t_ft, qos=qos_sensor())
    w_js = DataWriter(dp, t_js, qos=qos_sensor())
    # A reliable reader, as rclcpp's default subscription is: it matches only a reliable writer.
    r_out = DataReader(dp, t_out, qos=qos_reliable(4000))
    r_res = DataReader(dp, t_res, qos=qos_reliable())
    w_rq = DataWriter(dp, t_rq, qos=qos_reliable())
    r_rr = DataReader(dp, t_rr, qos=qos_reliable())

    base, mid, top = spec["frames"]
    w_static.write(TFMessage(transforms=[transform(base, mid, 0, spec["t_base_mid"])]))
    samples = spec["samples"]
    sent_at = {}
    received = {}
    latencies = []

    def drain():
        for m in r_out.take(N=1000):
            if not isinstance(m, WrenchStamped):
                continue
            k = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            f, t = m.wrench.force, m.wrench.torque
            received[k] = [m.header.frame_id, f.x, f.y, f.z, t.x, t.y, t.z]
            if k in sent_at:
                latencies.append(time.perf_counter() - sent_at.pop(k))

    def send(i, reference):
        s = samples[i % len(samples)]
        ns = spec["t0_ns"] + i * spec["period_ns"]
        # Servo angles of this sample and the next (a servo stream running ahead), stamped
        # by a clock servo_lead_ns ahead of the pose clock: only the node's clock offset
        # makes it pick this sample's angle.
        for k in (i, i + 1):
            js_ns = spec["t0_ns"] + k * spec["period_ns"] + spec["servo_lead_ns"]
            w_js.write(JointState(header=Header(stamp=stamp(js_ns), frame_id=""),
                                  name=["other", spec["joint"]],
                                  position=[9.0, samples[k % len(samples)]["servo"]],
                                  velocity=[], effort=[]))
        time.sleep(0.0005)
        sent_at[ns + spec["pose_offset_ns"]] = time.perf_counter()
        w_tf.write(TFMessage(transforms=[transform(mid, top, ns, s["t_mid_top"])]))
        if reference:
            # An F/T driver whose stamps are ft_lag_ns late.
            w_ft.write(WrenchStamped(header=Header(stamp=stamp(ns - spec["ft_lag_ns"]),
                                                   frame_id="ft_sensor"),
                                     wrench=Wrench(force=Vector3(*s["reference"][:3]),
                                                   torque=Vector3(*s["reference"][3:]))))
        return ns

    i = 0
    # Discovery: until the node's first wrench comes back.
    deadline = time.time() + 20
    while not received:
        if time.time() > deadline:
            sys.exit("cyclone peer: no wrench on rt/leap/wrench within 20 s")
        send(i, False)
        i += 1
        time.sleep(0.05)
        drain()
    time.sleep(0.3)
    drain()
    received.clear()
    sent_at.clear()
    latencies.clear()

    phase1 = []
    for _ in range(spec["phase1"]):
        t_step = time.perf_counter()
        ns = send(i, False)
        phase1.append(ns)
        i += 1
        # Poll until this pose's wrench is back (latency), then keep the 200 Hz pace.
        key = ns + spec["pose_offset_ns"]
        while key not in received and time.perf_counter() - t_step < 0.02:
            drain()
        rest = spec["period_ns"] * 1e-9 - (time.perf_counter() - t_step)
        if rest > 0:
            time.sleep(rest)
        drain()
    time.sleep(0.3)
    drain()
    out = {"phase1_sent": phase1, "phase1": {str(k): v for k, v in received.items()}}
    lat = sorted(latencies)
    out["latency_s"] = {"n": len(lat), "median": lat[len(lat) // 2] if lat else None,
                        "p99": lat[int(len(lat) * 0.99)] if lat else None}
    received.clear()

    # The Trigger service, as an rmw_cyclonedds client calls it.
    guid = 0x1234_5678_9ABC_DEF0
    t_call = time.time()
    w_rq.write(TriggerRequest(client_guid=guid, sequence_number=1,
                              structure_needs_at_least_one_member=0))
    reply = None
    deadline = time.time() + 15
    while reply is None:
        if time.time() > deadline:
            sys.exit("cyclone peer: no reply on rr/leap/adaptReply within 15 s")
        send(i, True)
        i += 1
        time.sleep(spec["period_ns"] * 1e-9)
        for r in r_rr.take(N=10):
            if isinstance(r, TriggerResponse):
                reply = r
    out["service_s"] = time.time() - t_call
    out["reply"] = {"client_guid": reply.client_guid, "sequence_number": reply.sequence_number,
                    "success": reply.success, "message": reply.message}
    deadline = time.time() + 5
    results = []
    while not results and time.time() < deadline:
        results = [m.data for m in r_res.take(N=10) if isinstance(m, String)]
        time.sleep(0.02)
    out["result_topic"] = results

    # After the adaptation.
    drain()
    received.clear()
    phase3 = []
    for _ in range(spec["phase3"]):
        phase3.append(send(i, False))
        i += 1
        time.sleep(spec["period_ns"] * 1e-9)
        drain()
    time.sleep(0.3)
    drain()
    out["phase3_sent"] = phase3
    out["phase3"] = {str(k): v for k, v in received.items()}
    out["samples_used"] = i
    with open(out_path + ".tmp", "w") as f:
        json.dump(out, f)
    import os
    os.replace(out_path + ".tmp", out_path)


def main_wrist(spec, out_path):
    """The wrist mode: everything the node sees is precomputed by the Rust test."""
    import shutil
    dp = DomainParticipant(0)
    topic = lambda name, ty: Topic(dp, name, ty)
    w_tf = DataWriter(dp, topic("rt/tf", TFMessage), qos=qos_tf())
    w_ft = DataWriter(dp, topic("rt/ft_sensor/wrench", WrenchStamped), qos=qos_sensor())
    w_js = DataWriter(dp, topic("rt/joint_states", JointState), qos=qos_sensor(50))
    r_out = DataReader(dp, topic(spec["output_topic"], WrenchStamped), qos=qos_reliable(4000))
    r_res = DataReader(dp, topic("rt/leap/adaptation_result", String), qos=qos_reliable())
    services = {}
    for ph in spec["phases"]:
        if "service" in ph and ph["service"] not in services:
            name = ph["service"]
            services[name] = (
                DataWriter(dp, topic("rq/" + name + "Request", TriggerRequest), qos=qos_reliable()),
                DataReader(dp, topic("rr/" + name + "Reply", TriggerResponse), qos=qos_reliable()))
    samples = spec["samples"]
    received = {}

    def drain():
        for m in r_out.take(N=1000):
            if isinstance(m, WrenchStamped):
                k = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                f, t = m.wrench.force, m.wrench.torque
                received[k] = [m.header.frame_id, f.x, f.y, f.z, t.x, t.y, t.z]

    def send(i, reference):
        s = samples[i]
        for j in s["joints"]:
            w_js.write(JointState(header=Header(stamp=stamp(j["ns"]), frame_id=""),
                                  name=j["names"], position=j["positions"],
                                  velocity=[], effort=[]))
        time.sleep(0.0005)
        w_tf.write(TFMessage(transforms=[transform(p, c, s["ns"], t) for p, c, t in s["edges"]]))
        if reference:
            r = s["reference"]
            w_ft.write(WrenchStamped(header=Header(stamp=stamp(s["ns"]), frame_id="ft_sensor"),
                                     wrench=Wrench(force=Vector3(*r[:3]), torque=Vector3(*r[3:]))))
        return s["ns"]

    # Discovery: until the node's first wrench comes back; then resume at a servo block.
    i = 0
    deadline = time.time() + 20
    while not received:
        if time.time() > deadline:
            sys.exit("cyclone wrist peer: no wrench on %s within 20 s" % spec["output_topic"])
        send(i, False)
        i += 1
        time.sleep(0.05)
        drain()
    time.sleep(0.3)
    drain()
    received.clear()
    block = spec["block"]

    def at_block(i):
        # Resume at the next servo block, its JointState sent well before its first pose.
        i = (i // block + 1) * block
        for j in samples[i]["joints"]:
            w_js.write(JointState(header=Header(stamp=stamp(j["ns"]), frame_id=""),
                                  name=j["names"], position=j["positions"],
                                  velocity=[], effort=[]))
        time.sleep(0.05)
        return i

    i = at_block(i)
    out = {}
    seq = 0
    for ph in spec["phases"]:
        if "count" in ph:
            sent = []
            for _ in range(ph["count"]):
                sent.append(send(i, False))
                i += 1
                time.sleep(spec["period_ns"] * 1e-9)
                drain()
            time.sleep(0.3)
            drain()
            out[ph["name"]] = {str(k): v for k, v in received.items() if k in set(sent)}
            out[ph["name"] + "_sent"] = sent
            received.clear()
        else:
            w_rq, r_rr = services[ph["service"]]
            seq += 1
            t_call = time.time()
            w_rq.write(TriggerRequest(client_guid=spec["guid"], sequence_number=seq,
                                      structure_needs_at_least_one_member=0))
            reply = None
            deadline = time.time() + 15
            while reply is None:
                if time.time() > deadline:
                    sys.exit("cyclone wrist peer: no reply on rr/%sReply within 15 s" % ph["service"])
                send(i, ph["reference"])
                i += 1
                time.sleep(spec["period_ns"] * 1e-9)
                for r in r_rr.take(N=10):
                    if isinstance(r, TriggerResponse):
                        reply = r
            shutil.copyfile(spec["weights_out"], spec["weights_out"] + "." + ph["name"])
            results = []
            deadline = time.time() + 5
            while not results and time.time() < deadline:
                results = [m.data for m in r_res.take(N=10) if isinstance(m, String)]
                time.sleep(0.02)
            out[ph["name"]] = {"client_guid": reply.client_guid,
                               "sequence_number": reply.sequence_number,
                               "success": reply.success, "message": reply.message,
                               "service_s": time.time() - t_call, "result_topic": results}
            i = at_block(i)
            drain()
            received.clear()
    out["samples_used"] = i
    with open(out_path + ".tmp", "w") as f:
        json.dump(out, f)
    import os
    os.replace(out_path + ".tmp", out_path)


if __name__ == "__main__":
    if json.load(open(sys.argv[1])).get("mode") == "wrist":
        main_wrist(json.load(open(sys.argv[1])), sys.argv[2])
    else:
        main()
