#!/usr/bin/python3
# SPDX-License-Identifier: MPL-2.0
"""A consumer of Frigate's MQTT API, written from its documentation only
(https://docs.frigate.video/integrations/mqtt), as a Home Assistant automation or a notifier
would be: it knows nothing of gst-plugin-novelty. tests/changeevents_mqtt.rs runs it against
changeevents mqtt-layout=frigate.

    frigate_consumer.py HOST PORT PREFIX SNAPSHOT_DIR

It subscribes to PREFIX/#, prints "subscribed" once it is, and then follows:
- PREFIX/events: {type, before, after}; of each tracked object (after.id) it keeps the camera,
  label, sub_label, start_time, end_time, top_score, box and has_snapshot, and the types seen;
- PREFIX/reviews: {type, before, after}; of each review item, its severity, its types and the
  detections (event ids) in after.data.detections;
- PREFIX/<camera>/<label>/snapshot: the JPEG of the latest object's best frame, saved at the
  end as SNAPSHOT_DIR/<camera>-<label>.jpg for the objects that have one (has_snapshot);
- PREFIX/available: until it says "stopped" (or "offline").
Then it prints one line of JSON, {"objects": [...], "reviews": [...], "available": [...]}.
"""

import json
import os
import sys
import time

import paho.mqtt.client as mqtt

host, port, prefix, snapshot_dir = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
objects = {}
order = []
reviews = {}
snapshots = {}
available = []
done = False


def on_connect(client, userdata, flags, rc):
    client.subscribe(prefix + "/#", qos=1)


def on_subscribe(client, userdata, mid, granted_qos):
    print("subscribed", flush=True)


def on_message(client, userdata, msg):
    global done
    topic = msg.topic
    if topic == prefix + "/events":
        m = json.loads(msg.payload)
        after = m["after"]
        if after["id"] not in objects:
            order.append(after["id"])
        o = objects.setdefault(after["id"], {"id": after["id"], "types": []})
        o["types"].append(m["type"])
        for key in ("camera", "label", "sub_label", "start_time", "end_time", "top_score",
                    "box", "has_snapshot"):
            o[key] = after[key]
        o["before_id"] = m["before"]["id"]
    elif topic == prefix + "/reviews":
        m = json.loads(msg.payload)
        after = m["after"]
        r = reviews.setdefault(after["id"], {"id": after["id"], "types": []})
        r["types"].append(m["type"])
        r["camera"] = after["camera"]
        r["severity"] = after["severity"]
        r["start_time"] = after["start_time"]
        r["end_time"] = after["end_time"]
        r["detections"] = after["data"]["detections"]
    elif topic.endswith("/snapshot"):
        parts = topic[len(prefix) + 1:].split("/")
        if len(parts) == 3:
            snapshots[(parts[0], parts[1])] = bytes(msg.payload)
    elif topic == prefix + "/available":
        state = msg.payload.decode()
        available.append(state)
        if state in ("stopped", "offline") and objects:
            done = True


client = mqtt.Client(client_id="frigate-consumer-%d" % os.getpid())
client.on_connect = on_connect
client.on_subscribe = on_subscribe
client.on_message = on_message
client.connect(host, port)
client.loop_start()
deadline = time.time() + 60
while not done and time.time() < deadline:
    time.sleep(0.05)
client.loop_stop()
for o in objects.values():
    data = snapshots.get((o["camera"], o["label"]))
    if o["has_snapshot"] and data is not None:
        o["snapshot"] = os.path.join(snapshot_dir, o["camera"] + "-" + o["label"] + ".jpg")
        with open(o["snapshot"], "wb") as f:
            f.write(data)
print(json.dumps({
    "objects": [objects[i] for i in order],
    "reviews": list(reviews.values()),
    "available": available,
}), flush=True)
