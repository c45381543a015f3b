# No logger (nothing under <run>/logs, no learning curve).
