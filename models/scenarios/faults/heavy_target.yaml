# Fault: the target is twice as heavy as the one the associative memory was
# learned with (0.2 kg): pushes move it less than predicted, so retrieval
# takes more actions, but it must still succeed.
target:
  mass_kg: 0.4
