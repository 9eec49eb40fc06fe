"""SIGTERM's exception is not caught by the services' ``except Exception`` guards."""

from __future__ import annotations

import pytest

from services.run.serial import Terminated


def test_terminated_passes_through_except_exception() -> None:
    def guarded() -> None:
        try:
            raise Terminated
        except Exception:  # noqa: BLE001 - the kind of guard around message handling
            pytest.fail("a SIGTERM was swallowed as a bad message")

    with pytest.raises(Terminated):
        guarded()
