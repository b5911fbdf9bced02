"""Wire messages: round trips, per-channel decoders, drop reasons, key -> type table."""

from __future__ import annotations

import random
import typing

import msgspec
import pytest

from executive import messages as m
from executive.bus import KeySpace
from planner.graph import Edge, InspectionGraph, Vertex
from planner.mission import Circle, SiteObject

_GRAPH = InspectionGraph(
    vertices=(Vertex(0, 0.0, 0.0), Vertex(1, 3.0, 4.0)),
    edges=(Edge(0, 0, 1, True, "boundary", 5.0, ("a",), ((0.0, 0.0), (3.0, 4.0))),),
    depot=0, inspection_regions=1, multiview_regions=0,
)


def _samples() -> dict[str, list]:
    status = m.MissionStatus(
        mission="x", phase="running", plan_seq=2, required=3, inspected=1, coverage=1 / 3,
        robots=[m.RobotStatus(robot="r1", state="driving", alive=True, plan_seq=2, edge=4, remaining=1.5, assigned=2, done=1, x=0.5, y=1.0)],
        dropped={"garbage": 2}, uninspected_objects=["a"], ignored=[], elapsed=1.0, graph_digest="d",
    )
    reply = m.Reply(ok=True, command="Status", message="fine", status=status)
    return {
        "heartbeat": [m.Heartbeat(robot="r1", seq=3, state="waiting", plan_seq=1)],
        "pose": [m.Pose(robot="r1", x=1.0, y=2.0, heading=0.5, plan_seq=1, state="driving", remaining=10.0)],
        "progress": [m.Progress(robot="r1", plan_seq=1, tour_index=0, edge=3, fraction=0.0, x=0, y=0, event="start", edges_done=[1, 2])],
        "tour": [m.TourReport(robot="r1", plan_seq=1, start=0, end=0, edges=[0, 0], waypoints=[(0.0, 0.0), (3.0, 4.0)], length=10.0, vertices=[0, 1, 0])],
        "state": [m.AgentState(robot="r1", plan_seq=1, state="home", assigned=[0], edges_done=[0], tour_index=2, edge=-1, to_vertex=0, x=0, y=0, graph_digest="d", steps=[(0, 0, 1)])],
        "assign": [m.Assignment(plan_seq=4, robot="r2", edges=[1, 5], start_vertex=3, end_vertex=0, graph_digest="abc")],
        "graph": [m.GraphMessage(mission="x", digest=m.graph_digest(_GRAPH), speed=2.0, graph=_GRAPH)],
        "control": [m.Control(seq=1, paused=True)],
        "command": [cls() for cls in (m.Status, m.Pause, m.Resume, m.Abort, m.Replan, m.RobotAdd)]
        + [m.RobotRemove(robot="r1"), m.Ignore(ids=["a", "b"]), m.AddObject(objects=[SiteObject(id="n", circle=Circle((1.0, 2.0), 3.0))])],
        "reply": [reply],
        "status": [status],
        "events": [m.MissionEvent(kind="lost", robot="r2", detail="token", plan_seq=3, robots=["r1"])],
        "commands": [m.CommandRecord(command=m.Pause(), reply=m.Reply(ok=True, command="Pause", message="ok"))],
    }


@pytest.mark.parametrize("channel", sorted(_samples()))
def test_round_trip_every_channel(channel):
    for msg in _samples()[channel]:
        data = m.encode(msg)
        back, reason = m.decode(channel, data)
        assert reason is None
        assert back == msg
        assert msgspec.json.decode(data)["type"] == type(msg).__name__
        assert isinstance(msg.stamp, float) and msg.stamp > 0


def test_every_message_type_has_a_channel_and_distinct_tags():
    tags = [cls.__name__ for cls in m.Message.__subclasses__()]
    assert len(tags) == len(set(tags))
    covered = set()
    for tp in m._CHANNEL_TYPES.values():
        covered.update(typing.get_args(tp) or (tp,))
    assert set(m.Message.__subclasses__()) <= covered


def test_decoder_drops_garbage_and_wrong_types():
    rng = random.Random(7)
    for _ in range(300):
        blob = rng.randbytes(rng.randint(0, 40))
        for channel in m.DECODERS:
            msg, reason = m.decode(channel, blob)
            assert msg is None and reason in ("garbage", "wrong_type")
    # valid JSON, wrong message type for the channel
    hb = m.encode(_samples()["heartbeat"][0])
    for channel in ("pose", "progress", "assign", "command", "status"):
        assert m.decode(channel, hb) == (None, "wrong_type")
    assert m.decode("heartbeat", b'{"type":"Heartbeat","robot":"r1"}') == (None, "wrong_type")
    assert m.decode("heartbeat", b"\xff\xfe") == (None, "garbage")
    assert m.decode("assign", b'{"type":"Assignment","plan_seq":"1"}')[1] == "wrong_type"


def test_drop_counter_counts_by_reason():
    c = m.DropCounter()
    for r in ["garbage", "garbage", "stale_plan_seq"]:
        c.drop(r)
    assert c.as_dict() == {"garbage": 2, "stale_plan_seq": 1} and c.total() == 3


def test_message_type_of_every_key():
    ks = KeySpace("Sparse Field")
    assert ks.root == "bcov/sparse-field"
    assert m.message_type(ks.heartbeat("r1")) is m.Heartbeat
    assert m.message_type(ks.pose("r1")) is m.Pose
    assert m.message_type(ks.progress("r7")) is m.Progress
    assert m.message_type(ks.tour("r1")) is m.TourReport
    assert m.message_type(ks.state("r1")) is m.AgentState
    assert m.message_type(ks.assign("r1")) is m.Assignment
    assert m.message_type(ks.graph) is m.GraphMessage
    assert m.message_type(ks.status) is m.MissionStatus
    assert m.message_type(ks.events) is m.MissionEvent
    assert m.message_type(ks.commands) is m.CommandRecord
    assert m.message_type(ks.control) is m.Control
    assert m.message_type(ks.command) is m.Command
    assert m.message_type(ks.alive("r1")) is None
    assert m.message_type("other/x/y") is None
    assert m.message_type(ks.robot("r1", "nope")) is None
    # every type is schema-able (the recorder writes msgspec.json.schema into MCAP)
    for key in (ks.heartbeat("r"), ks.command, ks.status, ks.graph, ks.assign("r")):
        assert msgspec.json.schema(m.message_type(key))


def test_graph_digest_detects_any_change():
    d = m.graph_digest(_GRAPH)
    moved = msgspec.structs.replace(_GRAPH, vertices=(Vertex(0, 0.0, 0.0), Vertex(1, 3.0, 4.000001)))
    assert m.graph_digest(moved) != d
    assert m.graph_digest(msgspec.json.decode(msgspec.json.encode(_GRAPH), type=InspectionGraph)) == d
