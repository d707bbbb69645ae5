# The training-set-size sweep of `amateur-drawings quickstart` (~4-6 minutes on 2 cores): the quickstart's own
# synthetic data and splits (quickstart_out/: 200 photos, val 40, nested sets 10 / 50 / 100 / 160), training sets
# of 10 and 50 images, one seed. Same models and rules as configs/sweep/synthetic_cpu.yaml (from scratch, a fixed
# budget per run with early stopping on val mAP), with a smaller budget: detector 160 iterations (lr step at 130,
# val every 40), pose 120 (step at 100, val every 30). At such budgets 160 images are seen only a few times and
# score no better than 50 (mAP noisy, not converged), so the quickstart compares 10 with 50. Only each run's best weights are kept
# (keep_training_state: false).
# From Python:  training.sweep.run_sweep_file("configs/sweep/quickstart.yaml", out_dir / "sweep",
#                   [f"annotations={...}", f"images_dir={...}", f"splits_dir={...}"], progress=True)
# then training.sweep.best_checkpoints(out_dir / "sweep") -> {"detector": BestRun, "pose": BestRun} for export.
annotations: quickstart_out/data/annotations.json
images_dir: quickstart_out/data/images
splits_dir: quickstart_out/splits
sizes: [10, 50]
seeds: [0]
keep_training_state: false
tasks:
  detector:
    config: configs/train/maskrcnn_r18w16_sweep_cpu.yaml
    overrides: ["schedule.max_iterations=160", "schedule.step_iterations=[130]", "evaluation.interval_iterations=40",
                "checkpoint.interval_iterations=40"]
  pose:
    config: configs/train/pose_r18w32_sweep_cpu.yaml
    overrides: ["schedule.max_iterations=120", "schedule.step_iterations=[100]", "evaluation.interval_iterations=30",
                "checkpoint.interval_iterations=30"]
