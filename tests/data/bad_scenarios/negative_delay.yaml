# A scripted delay change cannot make the link faster than instantaneous.
task: stack_blocks
events:
  - {at_s: 1.0, kind: outage, duration_ms: 200}
  - at_s: 2.0
    kind: link_delay
    link: uplink
    delay_ms: -5
