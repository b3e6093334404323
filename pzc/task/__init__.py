"""Task stage: a semantic task becomes a switched task (sampled plants, circuit modes
with their affine maps and guards, the mode graph with its costs), the object every
lowering pass and every structured solver works on."""
