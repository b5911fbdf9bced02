// A real Foxglove WebSocket client (@foxglove/ws-protocol 0.8 over `ws`) driving a live mission
// for tests/executive/test_foxglove_live.py.
//
// usage: node foxglove_client.js ws://127.0.0.1:PORT MESSAGES.jsonl TIMEOUT_S
//
// Client A subscribes to every channel, calls `pause`, checks that the robots hold, calls `resume`,
// checks that they move on, then follows the mission until /events says it finished.  Client B
// subscribes to every channel and then stops reading its socket.  Messages of A (at most 100 per
// channel) go to MESSAGES.jsonl for schema validation; the summary is one JSON line on stdout.
"use strict";
const fs = require("fs");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

const [url, messagesPath, timeoutS] = process.argv.slice(2);
const PROTOCOLS = ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL];
const MOVING = new Set(["driving", "returning", "waiting"]);
const out = fs.openSync(messagesPath, "w");
const summary = { steps: [], latencies_ms: [], robot_gaps_s: [], hold_updates: 0, hold_max_shift: 0 };
const t0 = Date.now();
const now = () => (Date.now() - t0) / 1000;
const step = (s) => summary.steps.push([Number(now().toFixed(3)), s]);

function finish(code, why) {
  summary.result = why;
  summary.elapsed_s = now();
  summary.b = bState;
  fs.closeSync(out);
  process.stdout.write(JSON.stringify(summary) + "\n");
  process.exit(code);
}
setTimeout(() => finish(1, "timeout"), Number(timeoutS) * 1000);

// foxglove-sdk (0.30) queues a channel's advertisement before it adds the channel to the client's
// table (connected_client.rs, advertise_channels), so a subscription sent at once can come back
// "Unknown channel ID: N" when the server thread is descheduled in between (seen on 2 loaded cores).
// The channel exists: ask again, as a client that wants the channel must.  Every retry is reported.
summary.resubscribed = [];
function retryUnknownChannels(client, name, advertised, onSubscribed) {
  client.on("unadvertise", (ids) => { for (const id of ids) advertised.delete(id); });
  client.on("status", (st) => {
    const m = /^Unknown channel ID: (\d+)$/.exec(st.message);
    const ch = m && advertised.get(Number(m[1]));
    if (!ch) return;
    summary.resubscribed.push([name, Number(now().toFixed(3)), ch.topic]);
    setTimeout(() => { if (advertised.has(ch.id)) onSubscribed(client.subscribe(ch.id), ch); }, 20);
  });
}

// --- client B: subscribes to everything, then stops reading -------------------------------------
const bState = { subscribed: 0, messages: 0, paused: false, closed: false };
const wsB = new WebSocket(url, PROTOCOLS);
const b = new FoxgloveClient({ ws: wsB });
b.on("advertise", (chans) => {
  for (const ch of chans) { b.subscribe(ch.id); bState.subscribed += 1; }
  if (!bState.paused && bState.subscribed > 0) {
    setTimeout(() => { wsB._socket.pause(); bState.paused = true; }, 100);
  }
});
b.on("message", () => { bState.messages += 1; });
b.on("close", () => { bState.closed = true; });
b.on("error", () => {});

// --- client C: joins mid-mission, must get the site, the whole plan and the robots at once ----------
function lateJoiner() {
  const late = { joined_at: now(), got: {} };
  summary.late = late;
  const c = new FoxgloveClient({ ws: new WebSocket(url, PROTOCOLS) });
  const topics = new Map();
  const cAdvertised = new Map(); // channel id -> channel, while advertised
  c.on("advertise", (chans) => {
    for (const ch of chans) {
      if (!["/scene/site", "/scene/plan", "/scene/robots"].includes(ch.topic)) continue;
      cAdvertised.set(ch.id, ch);
      topics.set(c.subscribe(ch.id), ch.topic);
    }
  });
  retryUnknownChannels(c, "late", cAdvertised, (sub, ch) => topics.set(sub, ch.topic));
  c.on("message", (m) => {
    const topic = topics.get(m.subscriptionId);
    if (!topic || late.got[topic]) return;
    const msg = JSON.parse(new TextDecoder().decode(m.data));
    late.got[topic] = { after_s: now() - late.joined_at, entities: msg.entities.map((e) => e.id) };
    if (Object.keys(late.got).length === 3) c.close();
  });
  c.on("error", () => {});
}

// --- client A --------------------------------------------------------------------------------------
const a = new FoxgloveClient({ ws: new WebSocket(url, PROTOCOLS) });
const subs = new Map(); // subscription id -> channel
const perChannel = new Map();
const services = new Map();
const calls = new Map();
let callId = 1;
let robots = null; // latest {robot: {x, y, state}}
let lastRobotsAt = null;
let phase = "wait-moving";
let hold = null;
let holdSince = 0;
let prev = null;

const aAdvertised = new Map(); // channel id -> channel, while advertised
a.on("advertise", (chans) => {
  for (const ch of chans) {
    aAdvertised.set(ch.id, ch);
    subs.set(a.subscribe(ch.id), ch);
  }
});
retryUnknownChannels(a, "a", aAdvertised, (sub, ch) => subs.set(sub, ch));
a.on("advertiseServices", (ss) => { for (const s of ss) services.set(s.name, s); });
a.on("serviceCallResponse", (r) => {
  const cb = calls.get(r.callId);
  calls.delete(r.callId);
  if (cb) cb(null, JSON.parse(new TextDecoder().decode(r.data)));
});
a.on("serviceCallFailure", (r) => {
  const cb = calls.get(r.callId);
  calls.delete(r.callId);
  if (cb) cb(new Error(r.message));
});
a.on("error", (e) => step(`error ${e}`));

function call(name, request, cb) {
  const s = services.get(name);
  if (!s) return cb(new Error(`no service ${name} (have ${[...services.keys()]})`));
  const id = callId++;
  calls.set(id, cb);
  const data = new TextEncoder().encode(JSON.stringify(request));
  a.sendServiceCallRequest({ serviceId: s.id, callId: id, encoding: "json", data: new DataView(data.buffer) });
}

function poses(update) {
  const r = {};
  for (const e of update.entities) {
    if (!e.id.startsWith("robot/")) continue;
    r[e.metadata.find((kv) => kv.key === "robot").value] = {
      x: e.spheres[0].pose.position.x, y: e.spheres[0].pose.position.y,
      state: e.metadata.find((kv) => kv.key === "state").value,
    };
  }
  return r;
}
const shift = (p, q) => Math.hypot(p.x - q.x, p.y - q.y);

a.on("message", (m) => {
  const ch = subs.get(m.subscriptionId);
  if (!ch) return;
  const text = new TextDecoder().decode(m.data);
  const n = (perChannel.get(ch.topic) || 0) + 1;
  perChannel.set(ch.topic, n);
  if (n <= 100) {
    fs.writeSync(out, JSON.stringify({ topic: ch.topic, schemaName: ch.schemaName, schemaEncoding: ch.schemaEncoding,
                                       encoding: ch.encoding, schema: ch.schema, data: text }) + "\n");
  }
  const msg = JSON.parse(text);
  if (ch.topic === "/events" && /^finished\b/.test(msg.message) && msg.name === "supervisor") {
    step(`event ${msg.message}`);
    summary.per_channel = Object.fromEntries(perChannel);
    setTimeout(() => finish(phase === "follow" ? 0 : 1, phase === "follow" ? "finished" : `finished in ${phase}`), 300);
  }
  if (ch.topic !== "/scene/robots") return;
  const t = now();
  for (const e of msg.entities) {
    summary.latencies_ms.push(Date.now() - Number(BigInt(e.timestamp.sec) * 1000n + BigInt(Math.floor(e.timestamp.nsec / 1e6))));
  }
  const moving = robots && Object.values(robots).some((r) => MOVING.has(r.state));
  if (lastRobotsAt !== null && moving && phase !== "hold") summary.robot_gaps_s.push(t - lastRobotsAt);
  lastRobotsAt = t;
  prev = robots;
  robots = poses(msg);
  onRobots(t);
});

function onRobots(t) {
  const names = Object.keys(robots);
  if (phase === "wait-moving") {
    if (prev && names.some((r) => prev[r] && MOVING.has(robots[r].state) && shift(robots[r], prev[r]) > 0.1)) {
      phase = "pausing";
      step("robots moving; calling pause");
      call("pause", {}, (err, reply) => {
        if (err || !reply.ok) return finish(1, `pause failed: ${err || reply.message}`);
        step(`pause reply: ${reply.message}`);
        phase = "wait-hold";
      });
    }
  } else if (phase === "wait-hold") {
    // a robot that joined after the pause may still be starting or planning: not moving either
    if (names.every((r) => !MOVING.has(robots[r].state)) && names.some((r) => robots[r].state === "holding")) {
      hold = JSON.parse(JSON.stringify(robots));
      holdSince = t;
      phase = "hold";
      step(`no robot moving: ${names.map((r) => robots[r].state).join(",")}`);
    }
  } else if (phase === "hold") {
    summary.hold_updates += 1;
    for (const r of names) if (hold[r]) summary.hold_max_shift = Math.max(summary.hold_max_shift, shift(robots[r], hold[r]));
    if (t - holdSince >= 1.0) {
      phase = "resuming";
      step(`held for ${(t - holdSince).toFixed(2)} s, max shift ${summary.hold_max_shift}; calling resume`);
      call("resume", {}, (err, reply) => {
        if (err || !reply.ok) return finish(1, `resume failed: ${err || reply.message}`);
        step(`resume reply: ${reply.message}`);
        phase = "wait-move-on";
      });
    }
  } else if (phase === "wait-move-on") {
    const moved = names.filter((r) => hold[r] && shift(robots[r], hold[r]) > 0.5);
    if (moved.length) {
      phase = "status";
      step(`moving on: ${moved.join(",")}`);
      lateJoiner();
      call("status", {}, (err, reply) => {
        if (err || !reply.ok) return finish(1, `status failed: ${err || reply.message}`);
        summary.status_phase = reply.status && reply.status.phase;
        step(`status reply: phase ${summary.status_phase}`);
        call("robot_remove", {}, (err2) => {  // a bad request: a call failure naming the field
          summary.bad_request = err2 ? String(err2.message) : "accepted";
          phase = "follow";
        });
      });
    }
  }
}
