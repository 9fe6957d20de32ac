"""A node's private parameters, read once."""

from __future__ import annotations

from typing import Any

import rospy


def private_params() -> tuple[dict[str, Any], str]:
    """The node's ``~`` parameters (one ``get_param`` call, a copy the caller may change) and its
    resolved private namespace with a trailing slash, the prefix that names them in errors."""
    ns = rospy.resolve_name("~")
    return dict(rospy.get_param("~", {})), ns if ns.endswith("/") else ns + "/"
