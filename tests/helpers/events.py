"""Prefect events read back from the API, and deploy/automations.yaml's automations as the server parses them."""

import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]


def events_of_run(name: str, flow_run_id) -> list:
    """The events called ``name`` related to the flow run, once the server has stored them."""
    from prefect import get_client
    from prefect.events.filters import EventFilter, EventNameFilter, EventRelatedFilter

    flt = EventFilter(event=EventNameFilter(name=[name]),
                      related=EventRelatedFilter(id=[f"prefect.flow-run.{flow_run_id}"]))
    with get_client(sync_client=True) as client:
        for _ in range(60):
            if client.read_events(flt, limit=50).events:
                time.sleep(1.0)  # and any later ones of the same run
                return client.read_events(flt, limit=50).events
            time.sleep(0.5)
    return []


def automation(name: str):
    """The automation of deploy/automations.yaml, parsed as ``prefect automation create`` and the server do."""
    from prefect.events.schemas.automations import AutomationCore
    from prefect.server.events.schemas.automations import AutomationCore as ServerAutomation

    data = yaml.safe_load((ROOT / "deploy" / "automations.yaml").read_text())
    (entry,) = [a for a in data["automations"] if a["name"] == name]
    return ServerAutomation.model_validate(AutomationCore.model_validate(entry).model_dump(mode="json"))


def received(event):
    from prefect.server.events.schemas.events import ReceivedEvent

    return ReceivedEvent.model_validate(event.model_dump(mode="json"))
