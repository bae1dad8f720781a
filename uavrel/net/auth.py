"""A run's credentials and access-control policy (docs/RUNTIME.md "Threat model").

Every run gets fresh secrets, written by the launcher into ``RUN/auth/`` (directory 0700,
files 0600) before it spawns anything; children get the *path* of their file on argv,
never a secret (argv is world-readable in ``/proc``):

``users.txt``       the routers' Zenoh user-password dictionary (``user:password`` lines)
``sched.json``      the scheduler: its user, the run key, every UAV's key, its Zenoh id
``router.json``     a router on another host (``uavrel swarm router``)
``tracker.json``    the tracker agent
``uav-NNN.json``    UAV NNN: its user, the run key and its own UAV key

What each secret is for:

* **user / password** (Zenoh ``transport/auth/usrpwd``): a router refuses a session
  without a valid pair, and the access-control policy (:func:`acl_config`) names its
  subjects by user, so each session has exactly its principal's rights;
* **run key**: every sample, query and reply of the run carries
  ``HMAC-SHA256(run key, key expression, payload)`` in its Zenoh attachment
  (:func:`tag`); receivers drop what does not verify (a foreign process that reaches
  the data plane some other way, e.g. through a router of its own);
* **UAV key** (one per UAV, known to that UAV and the scheduler): registration and
  readiness carry :func:`register_proof`, so nobody can register as UAV *i* without
  UAV *i*'s file.

All pure functions here (generation into a directory, loading, the ACL and Zenoh config
fragments, MACs) are tested in ``tests/net/test_auth.py``.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
import stat
from dataclasses import dataclass, field
from pathlib import Path

from uavrel.net.keys import Keys

AUTH_DIR = "auth"
USERS_FILE = "users.txt"
SCHED_USER = "sched"
ROUTER_USER = "router"
TRACKER_USER = "tracker"
TAG_LEN = 32

#: every message type Zenoh's access control knows (1.10)
ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query")


class AuthError(ValueError):
    """Missing, unreadable, foreign or too widely readable credentials; one line."""


def uav_user(uav: int) -> str:
    return f"uav-{int(uav)}"


def cred_name(who: int | str) -> str:
    """File name of a principal's credentials: ``uav-003.json``, ``sched.json``, ..."""
    return f"uav-{int(who):03d}.json" if isinstance(who, int) else f"{who}.json"


@dataclass(frozen=True)
class Credentials:
    """One principal's credentials (the content of one 0600 file)."""

    run_id: str
    n_uavs: int
    user: str
    password: str
    run_key: bytes
    sched_zid: str                                  # the scheduler router's fixed Zenoh id
    uav: int | None = None
    uav_key: bytes | None = None                    # UAV files: its own key
    uav_keys: dict[int, bytes] = field(default_factory=dict)   # the scheduler's file: all of them
    path: Path | None = None

    @property
    def dictionary_file(self) -> Path:
        if self.path is None:
            raise AuthError("credentials not loaded from a file: no user dictionary next to them")
        return self.path.parent / USERS_FILE

    def to_json(self) -> dict:
        d = {"run_id": self.run_id, "n_uavs": self.n_uavs, "user": self.user, "password": self.password,
             "run_key": self.run_key.hex(), "sched_zid": self.sched_zid}
        if self.uav is not None:
            d.update(uav=self.uav, uav_key=(self.uav_key or b"").hex())
        if self.uav_keys:
            d["uav_keys"] = {str(i): k.hex() for i, k in sorted(self.uav_keys.items())}
        return d


def _new_zid() -> str:
    """A Zenoh id: lowercase hex, no leading zero (Zenoh refuses one), 128 bits at most."""
    while True:
        z = secrets.token_hex(16)
        if z[0] != "0":
            return z


def _write_private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.fchmod(fd, 0o600)          # whatever the umask
        data = text.encode()
        while data:
            data = data[os.write(fd, data):]
    finally:
        os.close(fd)


def generate(run_dir: Path, run_id: str, n_uavs: int) -> Path:
    """Fresh credentials for every principal of a run in ``run_dir/auth`` (0700 / 0600).

    Refuses an existing directory: credentials are never reused or overwritten."""
    Keys(run_id)                       # a valid run id
    d = Path(run_dir) / AUTH_DIR
    try:
        d.mkdir(mode=0o700)
    except FileExistsError:
        raise AuthError(f"{d} exists already: every run gets fresh credentials") from None
    os.chmod(d, 0o700)
    run_key, zid = secrets.token_bytes(32), _new_zid()
    uav_keys = {i: secrets.token_bytes(32) for i in range(1, n_uavs + 1)}
    users = {SCHED_USER: None, ROUTER_USER: None, TRACKER_USER: None, **{uav_user(i): i for i in uav_keys}}
    lines = []
    for user, uav in users.items():
        pw = secrets.token_hex(24)
        lines.append(f"{user}:{pw}")
        c = Credentials(run_id, n_uavs, user, pw, run_key, zid, uav=uav,
                        uav_key=uav_keys[uav] if uav is not None else None,
                        uav_keys=uav_keys if user == SCHED_USER else {})
        _write_private(d / cred_name(uav if uav is not None else user), json.dumps(c.to_json(), indent=1))
    _write_private(d / USERS_FILE, "\n".join(lines) + "\n")
    return d


def _check_private(path: Path) -> None:
    st = path.stat()
    if st.st_uid != os.getuid():
        raise AuthError(f"{path} belongs to another user (uid {st.st_uid})")
    if stat.S_IMODE(st.st_mode) & 0o077:
        raise AuthError(f"{path} is readable by others (mode {stat.S_IMODE(st.st_mode):04o}); chmod 600 it")


def load(path: Path) -> Credentials:
    """Read one principal's file; it must be ours and not readable by group or others."""
    path = Path(path)
    try:
        _check_private(path)
        d = json.loads(path.read_text())
        return Credentials(
            run_id=str(d["run_id"]), n_uavs=int(d["n_uavs"]), user=str(d["user"]), password=str(d["password"]),
            run_key=bytes.fromhex(d["run_key"]), sched_zid=str(d["sched_zid"]),
            uav=int(d["uav"]) if d.get("uav") is not None else None,
            uav_key=bytes.fromhex(d["uav_key"]) if d.get("uav_key") else None,
            uav_keys={int(i): bytes.fromhex(k) for i, k in (d.get("uav_keys") or {}).items()},
            path=path.resolve())
    except FileNotFoundError:
        raise AuthError(f"no credentials file {path} (the launcher writes RUN_DIR/{AUTH_DIR}/)") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise AuthError(f"bad credentials file {path}: {type(exc).__name__}: {exc}") from None


def find(run_dir: Path, who: int | str, explicit: Path | None = None, run_id: str | None = None) -> Credentials:
    """``explicit`` if given, else ``run_dir/auth/<who>.json``; with ``run_id``, refused unless the
    file is this run's and, for a UAV id, that UAV's (a copied or mistyped file fails here, in one
    line, rather than as a refused session later)."""
    c = load(explicit if explicit is not None else Path(run_dir) / AUTH_DIR / cred_name(who))
    if run_id is not None and (c.run_id != run_id or (isinstance(who, int) and c.uav != who)):
        whose = f"UAV {c.uav} of run {c.run_id!r}" if c.uav is not None else f"run {c.run_id!r}"
        wanted = f"UAV {who} of {run_id!r}" if isinstance(who, int) else f"{run_id!r}"
        raise AuthError(f"{c.path} holds the credentials of {whose}, not of {wanted}")
    return c


# ------------------------------------------------------------------ Zenoh config
def usrpwd(c: Credentials, router: bool = False) -> dict:
    """``transport/auth/usrpwd``: a client's user and password; a router also checks others
    against the run's dictionary."""
    d = {"user": c.user, "password": c.password}
    if router:
        d["dictionary_file"] = str(c.dictionary_file)
    return d


def acl_config(run_id: str, n_uavs: int, upstream_zid: str | None = None) -> dict:
    """The router's ``access_control`` for a run: default deny, one subject per principal.

    * UAV *i*: put on ``radio/<i>/*`` and ``ctrl/uav/<i>/*``; liveliness token ``alive/<i>``;
      subscribe to the radio plane, the scheduler's commands and its own slot grants
      (``ctrl/sched/grant/<i>``); watch ``alive/sched``;
      query the register queryable; receive what it subscribed to and the replies;
    * tracker: the same listening rights, no put, no token;
    * ``router`` (a router of another host): everything in the run's key space except
      what only the scheduler does (put on ``ctrl/sched/**``, declare a queryable, the
      ``alive/sched`` token), since it relays that host's UAVs (its own ACL holds them
      to their keys);
    * ``upstream_zid`` (on such a router: the scheduler's router it links to): everything
      in the run's key space;
    * nobody: the admin space ``@/**`` or any other key.

    The scheduler's own declarations are local to its router and not subject to the ACL.
    """
    k = Keys(run_id)
    rules: list[dict] = []
    policies: list[dict] = []

    def rule(rid: str, flows: list[str], msgs: list[str], keys: list[str], permission: str = "allow") -> str:
        rules.append({"id": rid, "permission": permission, "flows": flows, "messages": msgs, "key_exprs": keys})
        return rid

    listen = [
        rule("listen-declare", ["ingress"], ["declare_subscriber"], [k.radio_all, k.sched_cmd]),
        rule("listen-deliver", ["egress"], ["put"], [k.radio_all, k.sched_cmd]),
        rule("sched-alive-watch", ["ingress"], ["declare_liveliness_subscriber", "liveliness_query"],
             [k.alive("sched")]),
        rule("sched-alive-deliver", ["egress"], ["liveliness_token"], [k.alive("sched")]),
        # a client publisher sends only while it knows a matching subscriber (write-side
        # filtering): without these declarations egress, its second put on a key never left it
        rule("see-subscribers", ["egress"], ["declare_subscriber"], [k.radio_all, k.uav_ctrl_all]),
        rule("see-register", ["egress"], ["declare_queryable"], [k.sched_register]),
        rule("register-ask", ["ingress"], ["query"], [k.sched_register]),
        rule("register-answer", ["egress"], ["reply"], [k.sched_register]),
    ]
    subjects = [{"id": "listeners", "usernames": [uav_user(i) for i in range(1, n_uavs + 1)] + [TRACKER_USER]}]
    policies.append({"id": "listeners", "rules": listen, "subjects": ["listeners"]})
    for i in range(1, n_uavs + 1):
        own = [rule(f"uav-{i}-put", ["ingress"], ["put"], [f"{k.base}/radio/{i}/*", f"{k.base}/ctrl/uav/{i}/*"]),
               rule(f"uav-{i}-token", ["ingress"], ["liveliness_token"], [k.alive(i)]),
               rule(f"uav-{i}-grant-declare", ["ingress"], ["declare_subscriber"], [k.sched_grant(i)]),
               rule(f"uav-{i}-grant-deliver", ["egress"], ["put"], [k.sched_grant(i)])]
        subjects.append({"id": uav_user(i), "usernames": [uav_user(i)]})
        policies.append({"id": uav_user(i), "rules": own, "subjects": [uav_user(i)]})
    relay = [rule("router-relay", ["ingress", "egress"], list(ALL_MESSAGES), [k.everything]),
             rule("router-not-sched-cmd", ["ingress"], ["put", "delete"], [f"{k.base}/ctrl/sched/**"], "deny"),
             rule("router-not-queryable", ["ingress"], ["declare_queryable"], [k.everything], "deny"),
             rule("router-not-sched-token", ["ingress"], ["liveliness_token"], [k.alive("sched")], "deny")]
    subjects.append({"id": ROUTER_USER, "usernames": [ROUTER_USER]})
    policies.append({"id": ROUTER_USER, "rules": relay, "subjects": [ROUTER_USER]})
    if upstream_zid is not None:
        up = [rule("upstream", ["ingress", "egress"], list(ALL_MESSAGES), [k.everything])]
        subjects.append({"id": "upstream", "zids": [upstream_zid]})
        policies.append({"id": "upstream", "rules": up, "subjects": ["upstream"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


# -------------------------------------------------------------------------- MACs
def tag(run_key: bytes, key_expr: str, payload: bytes) -> bytes:
    """HMAC-SHA256 over the key expression and the payload (binds a message to its key)."""
    return hmac.new(run_key, key_expr.encode() + b"\0" + payload, hashlib.sha256).digest()


def tag_ok(run_key: bytes, key_expr: str, payload: bytes, got: bytes | None) -> bool:
    return got is not None and len(got) == TAG_LEN and hmac.compare_digest(tag(run_key, key_expr, payload), got)


def register_proof(uav_key: bytes, run_id: str, uav: int, op: str, pid: object, nonce: bytes) -> bytes:
    """What a UAV shows to register (or report ready): only UAV ``uav``'s key makes it."""
    msg = json.dumps(["uavrel-register", run_id, int(uav), op, pid, nonce.hex()], default=repr).encode()
    return hmac.new(uav_key, msg, hashlib.sha256).digest()


def check_register(c: Credentials, uav: int, op: str, pid: object, nonce: object, proof: object) -> str | None:
    """None if ``proof`` is UAV ``uav``'s; otherwise why not (the scheduler's side)."""
    key = c.uav_keys.get(uav)
    if key is None:
        return f"no key for UAV {uav}"
    if not isinstance(nonce, bytes) or len(nonce) < 16 or not isinstance(proof, bytes):
        return "no proof of the UAV's credential"
    if not hmac.compare_digest(register_proof(key, c.run_id, uav, op, pid, nonce), proof):
        return f"proof does not match UAV {uav}'s credential"
    return None


def bus_fields(c: Credentials, role: str = "client") -> dict:
    """:class:`~uavrel.net.zenoh_bus.BusConfig` fields of a principal: its user and password and
    the run key for every process; for a ``"scheduler"`` (the run's router) also the user
    dictionary, the ACL and its fixed Zenoh id; for a ``"router"`` of another host the same
    dictionary and ACL plus the scheduler's router as its trusted upstream."""
    if role not in ("client", "scheduler", "router"):
        raise ValueError(f"role {role!r}")
    f: dict = {"usrpwd": json.dumps(usrpwd(c, router=role != "client")), "mac_key": c.run_key}
    if role == "scheduler":
        f.update(access_control=json.dumps(acl_config(c.run_id, c.n_uavs)), zid=c.sched_zid)
    elif role == "router":
        f["access_control"] = json.dumps(acl_config(c.run_id, c.n_uavs, upstream_zid=c.sched_zid))
    return f
