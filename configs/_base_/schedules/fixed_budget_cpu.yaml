# The CPU sweeps' schedule (over mmdet_1x.yaml or mmpose_210e.yaml): a fixed iteration budget whatever the training
# set size (the child sets schedule.max_iterations and the lr step at a fixed iteration, schedule.step_iterations),
# evaluated every evaluation.interval_iterations with early stopping on the val metric (best.pth keeps the best
# weights). Every run thus takes the same number of gradient steps; a small training set is seen for more epochs and
# early stopping keeps its best point before it overfits. The paper trains each size "until convergence" with early
# stopping; this is that within a fixed budget.
schedule:
  epochs: 100000     # the budget is max_iterations
  step_epochs: []
evaluation:
  interval_epochs: 0
early_stopping:
  patience: 2
log_interval: 10
# One thread: on a shared 2-core machine two OpenMP threads stall at every barrier when another process holds a
# core (measured 3-4x slower per step under load). threads=2 when the machine is yours.
threads: 1
