"""Credentials and the access-control list of an authenticated lesc cluster (issue 10, part 5).

``lesc auth init DIR`` writes, for one router endpoint:

* ``credentials.txt`` — ``user:password`` lines, one random password per role user, read by the router;
* ``router.json5`` — user/password authentication (``transport/auth/usrpwd``) and an ``access_control``
  block with ``default_permission: "deny"``;
* ``<role>.json5`` for learner, lowlearner, planner, actor, evaluator and monitor — that role's credentials.

Start the router with ``lesc router --zenoh-config DIR/router.json5`` and every role with
``--zenoh-config DIR/<role>.json5`` (``lesc train --zenoh-config-dir DIR`` does both). What the ACL allows:

| who | may publish (put) | may serve (queryable, reply) |
|---|---|---|
| learner | ``weights/{actor,planner}``, ``status/learner/**``, ``control``, ``pool/new`` | ``weights/*/latest``, |
|         |                                                                         | ``pool/**``           |
| lowlearner | ``weights/low``, ``status/lowlearner/**`` | ``weights/low/latest`` |
| actor | ``transitions/**``, ``episode/**``, ``status/actor/**`` | — |
| evaluator | ``eval/**``, ``status/evaluator/**`` | — |
| planner | ``status/planner/**`` | ``planner/select`` |
| monitor (``lesc train``, ``lesc status``) | — (reads ``status/**`` and ``alive/**`` only) | — |

``lesc train`` writes one user per actor instead of the shared ``actor`` (``actor-<k>``: only
``transitions/actor-<k>``, ``episode/actor-<k>``, ``status/actor/<k>``), so an actor's credentials cannot feed
another actor's streams. Every role user may subscribe to and query anything under ``lesc/``; a client without
credentials cannot open a session at all. All keys are ``lesc/<run>/…``, any run. ``lesc auth init DIR --tls``
(services/transport/zenoh_mtls.py) applies the same table with certificates instead of passwords.
"""

from __future__ import annotations

import json
import secrets
from pathlib import Path
from typing import Any

ROLES = ("learner", "lowlearner", "planner", "actor", "evaluator", "monitor")
PUBLISH: dict[str, tuple[str, ...]] = {
    "learner": ("weights/actor", "weights/planner", "status/learner/**", "control", "pool/new"),
    "lowlearner": ("weights/low", "status/lowlearner/**"),
    "actor": ("transitions/**", "episode/**", "status/actor/**"),
    "evaluator": ("eval/**", "status/evaluator/**"),
    "planner": ("status/planner/**",),
}
SERVE: dict[str, tuple[str, ...]] = {
    "learner": ("weights/*/latest", "pool/**"),
    "lowlearner": ("weights/low/latest",),
    "planner": ("planner/select",),
}
EGRESS_ALL = ["put", "delete", "query", "reply", "declare_subscriber", "declare_queryable", "liveliness_token",
              "declare_liveliness_subscriber", "liveliness_query"]


def _keys(rel: tuple[str, ...] | list[str]) -> list[str]:
    return [f"lesc/*/{k}" for k in rel]


def actor_users(actors: int) -> tuple[str, ...]:
    """One user per actor, ``actor-<k>``, each allowed only its own streams (:func:`actor_publish`)."""
    return tuple(f"actor-{k}" for k in range(actors))


def actor_publish(user: str) -> tuple[str, ...]:
    """What actor user ``actor-<k>`` may publish: its transitions, episode summaries and status, no other's."""
    k = user.removeprefix("actor-")
    return (f"transitions/actor-{k}", f"episode/actor-{k}", f"status/actor/{k}")


def users_of(actors: int = 0) -> tuple[str, ...]:
    """The users of a cluster: :data:`ROLES`, with ``actors`` > 0 the shared ``actor`` user replaced by one per
    actor (``lesc train`` knows its actors; a compose file's replicas share ``actor``)."""
    return ROLES if actors <= 0 else tuple(r for r in ROLES if r != "actor") + actor_users(actors)


def access_control(subject_key: str = "usernames", actors: int = 0) -> dict[str, Any]:
    """The router's ``access_control`` block (zenoh 1.x: rules, subjects, policies). Each role's subject
    matches its name under ``subject_key``: ``usernames`` (user/password) or ``cert_common_names``
    (mTLS, services/transport/zenoh_mtls.py) — the same rules either way. ``actors`` > 0: one user per actor
    (:func:`users_of`), so an actor's credentials cannot feed another actor's streams."""
    users = users_of(actors)
    members = [u for u in users if u != "monitor"]
    rules: list[dict[str, Any]] = [
        {"id": "members-read", "permission": "allow", "flows": ["egress"], "messages": EGRESS_ALL,
         "key_exprs": ["lesc/**"]},
        {"id": "members-subscribe", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query"],
         "key_exprs": ["lesc/**"]},
        {"id": "members-alive", "permission": "allow", "flows": ["ingress"], "messages": ["liveliness_token"],
         "key_exprs": _keys(["alive/**"])},
        {"id": "monitor-read", "permission": "allow", "flows": ["egress"], "messages": EGRESS_ALL,
         "key_exprs": _keys(["status/**", "alive/**"])},
        {"id": "monitor-subscribe", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "liveliness_token"],
         "key_exprs": _keys(["status/**", "alive/**"])},
    ]
    policies: list[dict[str, Any]] = [
        {"rules": ["members-read", "members-subscribe", "members-alive"], "subjects": members},
        {"rules": ["monitor-read", "monitor-subscribe"], "subjects": ["monitor"]},
    ]
    publish = {u: PUBLISH[u] for u in PUBLISH if u in users} | {u: actor_publish(u) for u in actor_users(actors)}
    for role, keys in publish.items():
        rules.append({"id": f"{role}-publish", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put", "delete"], "key_exprs": _keys(keys)})
        policies.append({"rules": [f"{role}-publish"], "subjects": [role]})
    for role, keys in SERVE.items():
        rules.append({"id": f"{role}-serve", "permission": "allow", "flows": ["ingress"],
                      "messages": ["declare_queryable", "reply"], "key_exprs": _keys(keys)})
        policies.append({"rules": [f"{role}-serve"], "subjects": [role]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [{"id": r, subject_key: [r]} for r in users], "policies": policies}


def write_auth_configs(out_dir: Path, passwords: dict[str, str] | None = None,
                       mount_dir: str | None = None, actors: int = 0) -> dict[str, Path]:
    """Write credentials.txt, router.json5 and one <role>.json5 per role into ``out_dir``; returns the paths.
    Passwords are random (``secrets.token_urlsafe``) unless given. ``mount_dir`` is where the router will
    see the directory (e.g. ``/secrets`` in docker-compose; default: ``out_dir`` itself). Every file holds a
    password and is readable by its owner only (0600), ``mount_dir`` or not: the compose services run as root,
    which reads them; a service run as another ``user:`` needs the files' owner's uid. ``actors`` > 0: one user and
    one ``actor-<k>.json5`` per actor instead of the shared ``actor`` (:func:`users_of`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    users = users_of(actors)
    pw = {r: (passwords or {}).get(r) or secrets.token_urlsafe(18) for r in users}
    pw["router"] = (passwords or {}).get("router") or secrets.token_urlsafe(18)
    paths: dict[str, Path] = {}
    creds = out_dir / "credentials.txt"
    creds.write_text("".join(f"{r}:{pw[r]}\n" for r in users))
    paths["credentials"] = creds
    router = {"transport": {"auth": {"usrpwd": {"user": "router", "password": pw["router"],
                                                "dictionary_file": f"{mount_dir}/credentials.txt" if mount_dir
                                                else str(creds.resolve())}}},
              "access_control": access_control(actors=actors)}
    paths["router"] = out_dir / "router.json5"
    paths["router"].write_text("// lesc router: user/password authentication and the ACL "
                               "(services/transport/zenoh_auth.py)\n" + json.dumps(router, indent=2) + "\n")
    for role in users:
        client = {"transport": {"auth": {"usrpwd": {"user": role, "password": pw[role]}}}}
        paths[role] = out_dir / f"{role}.json5"
        paths[role].write_text(f"// lesc {role}: its credentials for the router (services/transport/zenoh_auth.py)\n"
                               + json.dumps(client, indent=2) + "\n")
    for p in paths.values():
        p.chmod(0o600)
    return paths
