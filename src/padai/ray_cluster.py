"""Joining or starting Ray, for the optional Ray engines (`padai train --engine rllib`,
`padai eval --ray`). Ray comes with the optional extra (`make setup EXTRAS=rllib`); nothing
else in padai imports it."""

from __future__ import annotations

import os
from typing import Any

from padai.config import ConfigError

INSTALL_HINT = 'make setup EXTRAS=rllib (pip install -r requirements-rllib.lock)'


def require(module: str, what: str) -> None:
    """ConfigError naming `what` needs and the install command unless `module` imports."""
    try:
        __import__(module)
    except ImportError as err:
        raise ConfigError(f'{what} needs {module.split(".")[0]}, an optional extra ({err}); '
                          f'install it with {INSTALL_HINT}') from None


def start_ray(address: str | None = None) -> None:
    """Join the Ray cluster at `address` ('auto': the one `ray start` started on this machine,
    'ray://HOST:PORT': a remote one through Ray Client), or start a local Ray for this process
    (None; no dashboard, its services on 127.0.0.1). A Ray already started in this process is
    used as it is. ConfigError naming the address if it cannot be joined."""
    import ray

    if ray.is_initialized():
        return
    # The C++ core's notes (an actor's restart policy, ...) are no news to a user of the CLI.
    os.environ.setdefault('RAY_BACKEND_LOG_LEVEL', 'fatal')
    kwargs: dict[str, Any] = {'include_dashboard': False, 'log_to_driver': False,
                              'configure_logging': True, 'logging_level': 'ERROR'}
    if address is None:
        kwargs['_node_ip_address'] = '127.0.0.1'
    try:
        ray.init(address=address, **kwargs)
    except (ConnectionError, RuntimeError, ValueError) as err:
        why = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ConfigError(f'--address {address}: cannot join that Ray cluster ({why})') from None
