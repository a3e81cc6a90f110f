# netem strings are parsed with netem's grammar; a stray token is an error.
task: stack_blocks
network:
  uplink: "delay 75ms 15ms"
  downlink: "delay 75ms 15ms sometimes"
