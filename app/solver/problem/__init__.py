"""The problem a job poses: the validated document as numbers, the reference motion, the mesh, the
limits and the static bound."""
