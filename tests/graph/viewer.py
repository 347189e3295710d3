"""An independent Foxglove WebSocket client for the live_view tests: ``websockets`` speaking the
protocol (subprotocol ``foxglove.sdk.v1``) and ``mcap_ros2``'s decoder reading the CDR bytes."""

import itertools
import json
import struct
import threading

from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from sma_nodes.nodes.rig_client import wait_until

__all__ = ["SUBPROTOCOL", "Viewer"]

SUBPROTOCOL = "foxglove.sdk.v1"
_MESSAGE_DATA, _TIME, _SERVICE_RESPONSE = 1, 2, 3  # server binary opcodes
_CLIENT_MESSAGE, _SERVICE_REQUEST = 1, 2  # client binary opcodes


class Viewer:
    """Connects, keeps what the server sends, and speaks for a test.

    ``read`` False: the connection's reader stops after the handshake (a frozen viewer):
    its one-frame queue fills, the socket's buffers fill, and the server has to drop.
    """

    def __init__(
        self, port: int, read: bool = True, subprotocol: str = SUBPROTOCOL, host="127.0.0.1"
    ):
        self.ws = connect(
            f"ws://{host}:{port}",
            subprotocols=[subprotocol],
            max_size=None,
            max_queue=None if read else 1,
            open_timeout=10,
            legacy=True,  # the connection lives as long as this object, not a with block
        )
        self.lock = threading.Lock()
        self.info = None
        self.channels = {}  # channel id -> advertised channel
        self.services = {}  # name -> advertised service
        self.received = {}  # topic -> [(log time ns, CDR bytes)]
        self.times = []  # server time broadcasts, ns
        self.statuses = []
        self.parameter_replies = {}  # request id -> parameters
        self.responses = {}  # call id -> (encoding, payload)
        self.failures = {}  # call id -> the server's message
        self._subscriptions = {}  # subscription id -> topic
        self._ids = itertools.count(1)
        self._decoders = DecoderFactory()
        self._thread = threading.Thread(target=self._read if read else self._read_once, daemon=True)
        self._thread.start()

    def _read_once(self):
        self._handle(self.ws.recv())  # serverInfo only, then never again

    def _read(self):
        try:
            for frame in self.ws:
                self._handle(frame)
        except ConnectionClosed:
            pass

    def _handle(self, frame):
        with self.lock:
            if isinstance(frame, str):
                self._text(json.loads(frame))
            else:
                self._binary(frame)

    def _text(self, message):
        op = message["op"]
        if op == "serverInfo":
            self.info = message
        elif op == "advertise":
            self.channels.update({c["id"]: c for c in message["channels"]})
        elif op == "unadvertise":
            for channel_id in message["channelIds"]:
                self.channels.pop(channel_id, None)
        elif op == "advertiseServices":
            self.services.update({s["name"]: s for s in message["services"]})
        elif op == "status":
            self.statuses.append(message)
        elif op == "serviceCallFailure":
            self.failures[message["callId"]] = message["message"]
        elif op == "parameterValues":
            self.parameter_replies[message.get("id")] = message["parameters"]

    def _binary(self, frame):
        op = frame[0]
        if op == _MESSAGE_DATA:
            subscription, log_time = struct.unpack_from("<IQ", frame, 1)
            topic = self._subscriptions[subscription]
            self.received.setdefault(topic, []).append((log_time, bytes(frame[13:])))
        elif op == _TIME:
            self.times.append(struct.unpack_from("<Q", frame, 1)[0])
        elif op == _SERVICE_RESPONSE:
            _, call, length = struct.unpack_from("<III", frame, 1)
            encoding = frame[13 : 13 + length].decode()
            self.responses[call] = (encoding, bytes(frame[13 + length :]))

    def channel(self, topic: str, timeout: float = 30.0) -> dict:
        """The advertised channel of ``topic``, once it is advertised."""

        def find():
            with self.lock:
                return next((c for c in self.channels.values() if c["topic"] == topic), None)

        wait_until(lambda: find() is not None, timeout, f"channel {topic} to be advertised")
        return find()

    def subscribe(self, *topic_names):
        subscriptions = []
        for topic in topic_names:
            channel = self.channel(topic)
            subscription = next(self._ids)
            with self.lock:
                self._subscriptions[subscription] = topic
            subscriptions.append({"id": subscription, "channelId": channel["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def messages(self, topic: str) -> list:
        """The messages of ``topic`` received so far, decoded from their advertised schema."""
        channel = self.channel(topic)
        schema = Schema(
            id=channel["id"],
            name=channel["schemaName"],
            encoding=channel["schemaEncoding"],
            data=channel["schema"].encode(),
        )
        with self.lock:
            received = list(self.received.get(topic, ()))
        decode = self._decoders.decoder_for("cdr", schema)
        return [decode(data) for _, data in received]

    def get_parameters(self, names=(), timeout=30.0) -> dict:
        """``{name: value}`` of the server's parameters ``names`` (all if empty)."""
        request = f"get-{next(self._ids)}"
        self.ws.send(
            json.dumps({"op": "getParameters", "parameterNames": list(names), "id": request})
        )
        wait_until(lambda: request in self.parameter_replies, timeout, "parameter values")
        return {p["name"]: p.get("value") for p in self.parameter_replies[request]}

    def set_parameters(self, timeout=30.0, **values) -> dict:
        """Set parameters (float values sent with their type); the values the server answers."""
        request = f"set-{next(self._ids)}"
        parameters = [
            {"name": k, "value": v, **({"type": "float64"} if isinstance(v, float) else {})}
            for k, v in values.items()
        ]
        self.ws.send(json.dumps({"op": "setParameters", "parameters": parameters, "id": request}))
        wait_until(lambda: request in self.parameter_replies, timeout, "parameter values")
        return {p["name"]: p.get("value") for p in self.parameter_replies[request]}

    def call_service(self, name: str, payload: bytes, timeout=30.0) -> bytes:
        """Call the advertised service ``name`` with CDR ``payload``; the CDR response."""
        wait_until(lambda: name in self.services, timeout, f"service {name} to be advertised")
        call = next(self._ids)
        encoding = b"cdr"
        header = struct.pack(
            "<BIII", _SERVICE_REQUEST, self.services[name]["id"], call, len(encoding)
        )
        self.ws.send(header + encoding + payload)
        wait_until(
            lambda: call in self.responses or call in self.failures,
            timeout,
            f"a response from {name}",
        )
        if call in self.failures:
            raise RuntimeError(f"{name} failed: {self.failures[call]}")
        return self.responses[call][1]

    def close(self):
        self.ws.close()
        self._thread.join(timeout=10)

    def drop(self):
        """Cut the connection without a closing handshake (a frozen viewer cannot take part in one)."""
        self.ws.socket.close()
