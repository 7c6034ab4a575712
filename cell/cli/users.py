"""``cell users``: the operator HMI's users in a cell's data folder (``DATA/users.json``, scrypt
hashes). ``add`` takes the password on standard input (one line), so it never shows in a process
list or a shell history."""

from __future__ import annotations

import argparse
import sys

from cell import config

ROLES = ("operator", "engineer", "admin")  # cell.hmi.users.Role (loaded only when used)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("users", help="the operator HMI's users (add, list)")
    action = p.add_subparsers(dest="users_action", metavar="ACTION", required=True)
    add = action.add_parser("add", help="add a user; the password is read from standard input")
    add.add_argument("name")
    add.add_argument("--role", required=True, choices=ROLES)
    add.add_argument(
        "--replace", action="store_true", help="replace an existing user's role and password"
    )
    listed = action.add_parser("list", help="list the users and their roles")
    for q in (add, listed):
        q.add_argument("--data", help="the cell's data folder (default: the config's)")
        q.add_argument(
            "--config", default=None, help="cell config YAML (default: built-in sim cell)"
        )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cell.hmi.users import UserError, UserStore

    try:
        data_dir = config.load(args.config).with_data_dir(args.data).data_dir
    except config.ConfigError as exc:
        print(f"cell users: {exc}", file=sys.stderr)
        return 2
    store = UserStore.in_data_dir(data_dir)
    if args.users_action == "list":
        for user in store.users().values():
            print(f"{user.name}\t{user.role.value}" + ("\tdisabled" if user.disabled else ""))
        return 0
    password = sys.stdin.readline().rstrip("\r\n")
    try:
        user = store.add(args.name, args.role, password, replace=args.replace)
    except UserError as exc:
        print(f"cell users add: {exc}", file=sys.stderr)
        return 2
    print(f"cell users add: {user.name} ({user.role.value}) in {store.path}")
    return 0
