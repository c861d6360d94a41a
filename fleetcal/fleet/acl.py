"""Zenoh access-control policy that binds each credential to its own robot's keys (pure).

One shared ``robot`` credential lets its holder spoof any robot's telemetry, squat ids, forge
acks and, through a router, forge commands. Here every robot (or, for batching agents, every
cell gateway) has its own subject, matched by username (usrpwd) or by certificate common name
(mutual TLS), and the policy starts from ``deny``:

- a robot may put its own ``telemetry`` and ``ack``, declare its liveliness token and
  subscribe to its own ``cmd`` key; a cell gateway may do the same for its cell's keys
  (``<cell>/telemetry`` batches included);
- only the coordinator's session publishes commands (it is the local session, which the ACL
  does not filter; toward each robot only that robot's ``cmd`` key is let out);
- operators may query the status and control queryables; robots may not;
- declarations the coordinator sends (its subscriptions, its liveliness watch, its
  queryables) are allowed out, so routing works;
- robots may watch the coordinator's own liveliness token (``<prefix>/coordinator``), so they
  know when their coordinator is gone.

The result is the ``access_control`` section of the coordinator's zenoh config.
"""

from __future__ import annotations

from typing import Any

ROBOT_IN = ["put", "declare_subscriber", "liveliness_token"]
COORDINATOR_OUT = [
    "declare_subscriber",
    "declare_queryable",
    "declare_liveliness_subscriber",
]


def _rule(rid: str, messages: list[str], flows: list[str], keys: list[str]) -> dict[str, Any]:
    return {
        "id": rid,
        "permission": "allow",
        "messages": messages,
        "flows": flows,
        "key_exprs": keys,
    }


def fleet_acl(
    site: str,
    fleet: dict[str, list[str]],
    *,
    per: str = "robot",
    subject: str = "usernames",
    operators: list[str] | None = None,
) -> dict[str, Any]:
    """The access-control config for a declared ``fleet`` (cell -> robot ids).

    ``per="robot"``: one subject per robot, named by its id; ``per="cell"``: one subject per
    cell gateway, named by the cell. ``subject`` is ``usernames`` or ``cert_common_names``.
    """
    if per not in ("robot", "cell"):
        raise ValueError("per must be 'robot' or 'cell'")
    if subject not in ("usernames", "cert_common_names"):
        raise ValueError("subject must be 'usernames' or 'cert_common_names'")
    root = f"fleetcal/{site}"
    rules = [
        _rule("coordinator-declarations", COORDINATOR_OUT, ["egress"], [f"{root}/**"]),
        _rule("coordinator-presence", ["liveliness_token"], ["egress"], [f"{root}/coordinator"]),
        _rule(
            "coordinator-watch",
            ["declare_liveliness_subscriber", "liveliness_query"],
            ["ingress"],
            [f"{root}/coordinator"],
        ),
    ]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    units: list[tuple[str, str, list[str]]] = []  # (subject name, cell, robots)
    for cell, robots in fleet.items():
        if per == "cell":
            units.append((cell, cell, list(robots)))
        else:
            units.extend((r, cell, [r]) for r in robots)
    for name, cell, robots in units:
        own_in = [f"{root}/{cell}/{r}/{leaf}" for r in robots for leaf in ("telemetry", "ack")]
        own_in += [f"{root}/{cell}/{r}" for r in robots]  # liveliness tokens
        own_in += [f"{root}/{cell}/{r}/cmd" for r in robots]  # its subscription
        if per == "cell":
            own_in += [f"{root}/{cell}/telemetry", f"{root}/{cell}/*/cmd"]
        cmds_out = [f"{root}/{cell}/{r}/cmd" for r in robots]
        rules.append(_rule(f"in-{name}", ROBOT_IN, ["ingress"], own_in))
        rules.append(_rule(f"cmd-to-{name}", ["put"], ["egress"], cmds_out))
        subjects.append({"id": f"subject-{name}", subject: [name]})
        policies.append(
            {
                "id": f"policy-{name}",
                "rules": [
                    f"in-{name}",
                    f"cmd-to-{name}",
                    "coordinator-declarations",
                    "coordinator-presence",
                    "coordinator-watch",
                ],
                "subjects": [f"subject-{name}"],
            }
        )
    if operators:
        rules.append(
            _rule(
                "operator-queries",
                ["query"],
                ["ingress"],
                [f"{root}/coordinator/status", f"{root}/coordinator/control"],
            )
        )
        rules.append(
            _rule(
                "operator-watch",
                ["liveliness_query", "declare_liveliness_subscriber", "declare_subscriber"],
                ["ingress"],
                [f"{root}/**"],
            )
        )
        rules.append(
            _rule(
                "operator-replies", ["reply", "liveliness_token", "put"], ["egress"], [f"{root}/**"]
            )
        )
        subjects.append({"id": "operators", subject: list(operators)})
        policies.append(
            {
                "id": "policy-operators",
                "rules": [
                    "operator-queries",
                    "operator-watch",
                    "operator-replies",
                    "coordinator-declarations",
                ],
                "subjects": ["operators"],
            }
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
