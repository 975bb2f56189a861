"""The satsplat worker protocol, version 1 (docs/formats.md, "The worker protocol").

JSON lines: the worker prints its handshake on stdout once its model is loaded, then reads one request per line
on stdin and answers each with one reply line, in order, until a ``shutdown`` request or the end of stdin.
Images travel as files (files.py). This module has no dependency beyond the standard library, so that the
loop can be tested without a model.
"""

import json
import sys
import time
import traceback

PROTOCOL_NAME = "satsplat-worker"
PROTOCOL_VERSION = 1
OPS = ("refine", "depth", "embed")
DEPTH_KINDS = ("depth", "disparity")


class RequestError(Exception):
    """A request that cannot be answered (bad fields, unreadable input, an op the backend lacks): the reply is
    ``ok: false`` with this message, and the loop goes on."""


def handshake_line(backend_name, capabilities):
    for op in capabilities:
        if op not in OPS:
            raise ValueError(f"unknown capability {op!r}")
    return json.dumps({"protocol": PROTOCOL_NAME, "version": PROTOCOL_VERSION, "backend": backend_name,
                       "capabilities": list(capabilities)})


def _field(req, key, kind, required=True, default=None):
    if key not in req or req[key] is None:
        if required:
            raise RequestError(f"the request has no '{key}'")
        return default
    value = req[key]
    if kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, kind)
    if not ok:
        raise RequestError(f"the request has a mistyped '{key}'")
    return value


def parse_request(line):
    """Returns the request as a dict with its fields checked; raises RequestError."""
    try:
        req = json.loads(line)
    except ValueError:
        raise RequestError(f"the request is not JSON: {line[:120]!r}") from None
    if not isinstance(req, dict):
        raise RequestError("the request is not a JSON object")
    _field(req, "id", int)
    op = _field(req, "op", str)
    if op == "shutdown":
        return req
    if op not in OPS:
        raise RequestError(f"the request has an unknown op '{op}'")
    _field(req, "input", str)
    _field(req, "output", str)
    req["prompt"] = _field(req, "prompt", str, required=False, default="")
    req["seed"] = _field(req, "seed", int, required=False, default=0)
    req["width"] = _field(req, "width", int, required=False, default=0)
    req["height"] = _field(req, "height", int, required=False, default=0)
    if req["seed"] < 0:
        raise RequestError("the request has a negative 'seed'")
    if req["width"] < 0 or req["height"] < 0:
        raise RequestError("the request asks for a negative size")
    return req


def request_id_of(line):
    """The integer id of a request line that cannot be parsed in full, or None."""
    try:
        req = json.loads(line)
    except ValueError:
        return None
    if isinstance(req, dict) and isinstance(req.get("id"), int) and not isinstance(req.get("id"), bool):
        return req["id"]
    return None


def ok_reply(request_id, output, seconds, depth_kind=None):
    reply = {"id": request_id, "ok": True, "output": output, "seconds": seconds}
    if depth_kind is not None:
        if depth_kind not in DEPTH_KINDS:
            raise ValueError(f"unknown depth_kind {depth_kind!r}")
        reply["depth_kind"] = depth_kind
    return json.dumps(reply)


def error_reply(request_id, message):
    one_line = " ".join(str(message).split()) or "(no message)"
    return json.dumps({"id": request_id, "ok": False, "error": one_line})


def serve(backend, lines_in, out, log=sys.stderr):
    """The loop: prints the backend's handshake on ``out``, then answers every request line of ``lines_in``.

    ``backend`` has ``name``, ``capabilities`` (op names) and ``answer(request) -> depth_kind or None`` which
    writes ``request["output"]`` atomically. Returns the process exit status (0).
    """
    out.write(handshake_line(backend.name, backend.capabilities) + "\n")
    out.flush()
    for line in lines_in:
        line = line.strip()
        if not line:
            continue
        try:
            req = parse_request(line)
        except RequestError as e:
            out.write(error_reply(request_id_of(line), e) + "\n")
            out.flush()
            continue
        if req["op"] == "shutdown":
            out.write(json.dumps({"id": req["id"], "ok": True, "seconds": 0.0}) + "\n")
            out.flush()
            return 0
        start = time.monotonic()
        try:
            if req["op"] not in backend.capabilities:
                raise RequestError(
                    f"backend '{backend.name}' cannot '{req['op']}'; its capabilities: "
                    + ", ".join(backend.capabilities))
            depth_kind = backend.answer(req)
            reply = ok_reply(req["id"], req["output"], time.monotonic() - start, depth_kind)
        except RequestError as e:
            reply = error_reply(req["id"], f"could not '{req['op']}' {req['input']}: {e}")
        except Exception as e:  # a model failure (out of memory, ...): the worker stays alive
            traceback.print_exc(file=log)
            reply = error_reply(req["id"], f"could not '{req['op']}' {req['input']}: {type(e).__name__}: {e}")
        out.write(reply + "\n")
        out.flush()
    return 0
