# Automations on pastel's events (flows/events.py): a notification for every failed scene of a dataset job
# and for every metric that regressed in a benchmark night. Both jobs end Completed with their partial
# results written; these events are what says something went wrong.
#   1. a notification block (Slack, e-mail, a webhook ...): `prefect block create slack-webhook`, or in the UI
#   2. its id (`prefect block ls`) in place of the zeros below, in both automations
#   3. prefect automation create --from-file deploy/automations.yaml
automations:
  - name: pastel-scene-failed
    description: A scene of a pastel dataset job failed (the other scenes went on).
    enabled: true
    trigger:
      type: event
      posture: Reactive
      expect: [pastel.scene.failed]
      match:
        prefect.resource.id: pastel.scene.*
      threshold: 1
      within: 0
    actions:
      - type: send-notification
        block_document_id: 00000000-0000-0000-0000-000000000000
        subject: "pastel: scene {{ event.payload.scene }} failed"
        body: |
          Scene {{ event.payload.scene }} ({{ event.payload.scene_root }}) failed in the
          {{ event.payload.stage }} stage: {{ event.payload.error }}
          Run folder: {{ event.payload.run_dir }}. Fix the input and run the job again: every finished
          stage is cached.
  - name: pastel-benchmark-regression
    description: A nightly pastel benchmark regressed beyond its tolerance.
    enabled: true
    trigger:
      type: event
      posture: Reactive
      expect: [pastel.benchmark.regression]
      match:
        prefect.resource.id: pastel.benchmark.*
      threshold: 1
      within: 0
    actions:
      - type: send-notification
        block_document_id: 00000000-0000-0000-0000-000000000000
        subject: "pastel: {{ event.resource.name }} regressed in {{ event.payload.metric }}"
        body: |
          {{ event.payload.metric }}: {{ event.payload.previous }} -> {{ event.payload.current }}
          (tolerance {{ event.payload.tolerance }}), compared with {{ event.payload.previous_record }}.
