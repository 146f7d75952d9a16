# The stage graph. `pipeline run` runs what is stale; see `pipeline run --help`.
# Params override each stage's config dataclass defaults (stages/<name>/config.py);
# profiles override params: smoke (tests, minutes), cpu (default, < 1 h on 2 cores),
# paper (the paper's scale, for a GPU).
default_profile: cpu
# A plain `pipeline run` (`make run`) builds these and their upstream: the ParkourFormer policy, its
# evaluation and its bundle. `pipeline run --to distill_eval` adds the height-scan teacher, its
# distilled depth student and their evaluation, with the ParkourFormer row if that policy is built
# (it is not trained for it); `--to tables` trains and compares every train instance of Tables 1-3.
default_targets: [evaluate, deploy]

stages:
  motion_retarget:
    entry: stages.motion_retarget.stage:run
    params:
      skeleton: lafan1
      bvh: []          # BVH files or folders (repo-relative); procedural clips are always generated
    outs:
      - artifacts/motion_retarget/motions.parquet
      - artifacts/motion_retarget/motions.mcap
      - artifacts/motion_retarget/quality.parquet
      - artifacts/motion_retarget/joint_stats.parquet
      - artifacts/motion_retarget/plots

  terrain_gen:
    entry: stages.terrain_gen.stage:run
    params:
      seed: 0
    outs:
      - artifacts/terrain_gen/terrain.npz
      - artifacts/terrain_gen/tiles.parquet
      - artifacts/terrain_gen/meshes
      - artifacts/terrain_gen/preview.png
      - artifacts/terrain_gen/profiles.png

  # One instance per actor of Tables 1-2 and per ablation of Table 3 (stages/train/README.md quotes the
  # paper for each): train@<key>, outputs in artifacts/train/<key>/. Instance params win over profiles.
  train:
    entry: stages.train.stage:run
    params:
      model: {actor: parkourformer}
    matrix:
      parkourformer: {}
      mlp: {model: {actor: mlp}}
      moe: {model: {actor: moe}}
      transformer: {model: {actor: transformer}}
      no_mse: {prediction: {loss_coef: 0.0}}
      no_rgbd:
        model: {actor_kwargs: {rgbd_query: false, conditional_ffn: false}}
        env: {depth: {enabled: false}}
      no_rgbd_query: {model: {actor_kwargs: {rgbd_query: false}}}
      no_future:
        model: {actor_kwargs: {prediction_head: false}}
        amp: {window_future: false}
      # The privileged teacher of the distill stage: reads the height scan, renders no depth. MLP: with
      # cpu_long's gait config from scratch, MLP and ParkourFormer teachers were about even per wall-clock
      # second over 34 min (4.6 against 6.8 s per iteration; ParkourFormer ahead per iteration from 250:
      # distill_eval README, "A teacher with the walking config"); benchmarks/teacher_choice.py ranks
      # every actor by learning per wall-clock second on this observation.
      teacher:
        model: {actor: mlp, perception: height_scan}
        env: {depth: {enabled: false}}
    deps:
      - artifacts/terrain_gen/terrain.npz
      - artifacts/terrain_gen/tiles.parquet
      - artifacts/motion_retarget/motions.parquet
    outs:
      - artifacts/train/checkpoints
      - artifacts/train/metrics.parquet
      - artifacts/train/tensorboard
      - artifacts/train/curves.png
      - artifacts/train/policy.onnx
      - artifacts/train/train_cfg.json
      - artifacts/train/train_tiles.parquet
      - artifacts/train/evaluation.json

  # The evaluation harness on the ParkourFormer policy alone (what `make run` builds).
  evaluate:
    entry: stages.distill_eval.stage:run
    params:
      policies: [{path: artifacts/train/parkourformer/checkpoints}]   # the newest checkpoint; add rows to compare
    deps:
      - artifacts/terrain_gen/terrain.npz
      - artifacts/terrain_gen/tiles.parquet
      - artifacts/train/parkourformer/checkpoints
      - artifacts/train/parkourformer/policy.onnx
      - artifacts/train/parkourformer/train_cfg.json
    outs:
      - artifacts/evaluate/eval.parquet
      - artifacts/evaluate/tables.md
      - artifacts/evaluate/tables.csv
      - artifacts/evaluate/success_heatmap.png
      - artifacts/evaluate/noise_sweep.png
      - artifacts/evaluate/trajectories.png
      - artifacts/evaluate/rollouts.mcap
      - artifacts/evaluate/video

  # DAgger from train@teacher (height scan) into a depth ParkourFormer (stages/distill_eval/README.md).
  distill:
    entry: stages.distill_eval.distill:run
    params:
      teacher: artifacts/train/teacher/checkpoints   # the newest checkpoint
    deps:
      - artifacts/terrain_gen/terrain.npz
      - artifacts/train/teacher/checkpoints
      - artifacts/train/teacher/train_cfg.json
      - artifacts/train/teacher/train_tiles.parquet
    outs:
      - artifacts/distill/checkpoints
      - artifacts/distill/policy.onnx
      - artifacts/distill/train_cfg.json
      - artifacts/distill/distill_metrics.parquet
      - artifacts/distill/distill_curves.png

  # Teacher (with its height scan), distilled student and, if present, the directly trained ParkourFormer on
  # one harness. train@parkourformer is an optional dep: `--to distill_eval` does not train it (~29 min on
  # cpu); once it exists (`make run`, or `pipeline run --to train@parkourformer`) this stage is stale and
  # its next run adds the row; a full `pipeline run` trains it first.
  distill_eval:
    entry: stages.distill_eval.stage:run
    params:
      policies: [{path: artifacts/train/teacher/checkpoints, name: "teacher (height scan)"},
                 {path: artifacts/distill/checkpoints, name: "student (distilled)"},
                 {path: artifacts/train/parkourformer/checkpoints, name: "parkourformer (direct)", optional: true}]
    deps:
      - artifacts/terrain_gen/terrain.npz
      - artifacts/terrain_gen/tiles.parquet
      - artifacts/train/teacher/checkpoints
      - artifacts/train/teacher/train_cfg.json
      - artifacts/distill/checkpoints
      - artifacts/distill/train_cfg.json
    optional_deps:
      - artifacts/train/parkourformer/checkpoints
      - artifacts/train/parkourformer/train_cfg.json
    outs:
      - artifacts/distill_eval/eval.parquet
      - artifacts/distill_eval/tables.md
      - artifacts/distill_eval/tables.csv
      - artifacts/distill_eval/success_heatmap.png
      - artifacts/distill_eval/noise_sweep.png
      - artifacts/distill_eval/trajectories.png
      - artifacts/distill_eval/rollouts.mcap
      - artifacts/distill_eval/video

  deploy:
    entry: stages.deploy.stage:run
    params:
      policy: artifacts/train/parkourformer/policy.onnx
      train_cfg: artifacts/train/parkourformer/train_cfg.json
      terrain: artifacts/terrain_gen/terrain.npz
      tiles: artifacts/train/parkourformer/train_tiles.parquet
    deps:
      - artifacts/train/parkourformer/policy.onnx
      - artifacts/train/parkourformer/train_cfg.json
      - artifacts/terrain_gen/terrain.npz
      - artifacts/train/parkourformer/train_tiles.parquet
    outs:
      - artifacts/deploy/bundle
      - artifacts/deploy/gate

  # Tables 1-3 of the paper and the training-dynamics figure over every train instance, all evaluated
  # on the same cells, episodes and seeds (stages/distill_eval/README.md).
  tables:
    entry: stages.distill_eval.compare:run
    deps:
      - artifacts/terrain_gen/terrain.npz
      - artifacts/terrain_gen/tiles.parquet
      # every instance of Tables 1-3 by name, not artifacts/train/*/...: the wildcard would train train@teacher too
      - artifacts/train/parkourformer/checkpoints
      - artifacts/train/parkourformer/train_cfg.json
      - artifacts/train/parkourformer/metrics.parquet
      - artifacts/train/mlp/checkpoints
      - artifacts/train/mlp/train_cfg.json
      - artifacts/train/mlp/metrics.parquet
      - artifacts/train/moe/checkpoints
      - artifacts/train/moe/train_cfg.json
      - artifacts/train/moe/metrics.parquet
      - artifacts/train/transformer/checkpoints
      - artifacts/train/transformer/train_cfg.json
      - artifacts/train/transformer/metrics.parquet
      - artifacts/train/no_mse/checkpoints
      - artifacts/train/no_mse/train_cfg.json
      - artifacts/train/no_mse/metrics.parquet
      - artifacts/train/no_rgbd/checkpoints
      - artifacts/train/no_rgbd/train_cfg.json
      - artifacts/train/no_rgbd/metrics.parquet
      - artifacts/train/no_rgbd_query/checkpoints
      - artifacts/train/no_rgbd_query/train_cfg.json
      - artifacts/train/no_rgbd_query/metrics.parquet
      - artifacts/train/no_future/checkpoints
      - artifacts/train/no_future/train_cfg.json
      - artifacts/train/no_future/metrics.parquet
    outs:
      - artifacts/tables/eval.parquet
      - artifacts/tables/tables.md
      - artifacts/tables/tables.csv
      - artifacts/tables/tables.tex
      - artifacts/tables/training_dynamics.png

profiles:
  smoke:
    motion_retarget:
      procedural: {duration_s: 3.0, stair_count: 2, walk_speeds: [1.0], turn_rates: [0.5]}
    terrain_gen:
      num_rows: 2
      tile_size: 4.0
      border_width: 1.0
      platforms: {platform: 1.0, tread: 0.5}
      gaps: {platform: 1.0}
      boxes: {size: [0.4, 0.8], count: 8}
      obstacles: {count: 25}
    train:
      iterations: 2
      num_steps_per_env: 8
      save_interval: 1
      # 0.2 s episodes: every env times out within the 16 steps, so episode metrics are logged.
      env: {num_envs: 8, terminations: {episode_length_s: 0.2}}
      ppo: {num_learning_epochs: 1, num_mini_batches: 2}
      amp: {hidden_dims: [64, 32]}
      evaluation: {steps: 10, episodes: 1}
    # as cpu's teacher: the 12 leg joints, so the chain runs a 12-action teacher, student and harness
    # The pyramidal cone (cpu keeps the elliptic): tests/test_distill_pipeline.py sees a teacher's physics reach
    # its student and both evaluations.
    train@teacher:
      env: {action_joints: [".*_hip_.*", ".*_knee_joint", ".*_ankle_.*"], friction_cone: pyramidal}
    evaluate:
      # the checkpoint and its ONNX export side by side (the ONNX row as an ablation: Table 3 is written too)
      policies: [{path: artifacts/train/parkourformer/checkpoints, name: smoke_pt},
                 {path: artifacts/train/parkourformer/policy.onnx, name: smoke_onnx, ablation: true}]
      protocol: {episodes: 1, episode_length_s: 1.0, num_envs: 36}
      noise: [clean, train, "gaussian:0.1", "latency:100"]
      record_s: 0.4
      video: false
    distill:
      iterations: 3
      num_envs: 8
      num_steps_per_env: 8
      save_interval: 1
      gradient_length: 4
      teacher_prob: {anneal_iterations: 2}
    distill_eval:
      protocol: {episodes: 1, rows: [0], episode_length_s: 1.0, num_envs: 27}
      noise: [clean, train]
      record_s: 0.4
      video: false
    # A 2-iteration policy cannot stand: smoke records the gate's failure in sim2sim.json and publishes.
    deploy:
      require_sim2sim: false
      gate: {policy_s: 2.0}
    # every train instance on 9 cells (row 0 of each type), 1 episode of 1 s each
    tables:
      protocol: {episodes: 1, rows: [0], episode_length_s: 1.0, num_envs: 9}
  cpu:
    # ~30 min on a quiet 2-core machine (280 iterations x 6.3 s, benchmarks/train_iteration.py); make
    # run measured 46.7 min with 320 iterations (train 35.8, distill_eval 6.1, deploy gate 4.7), so 280
    # keeps it <= 45 min with retargeting and terrain. 384 envs on rows 0-2 of every type, a smaller
    # discriminator, 2 epochs, a smaller entropy bonus, no observation noise, pushes or joint offsets, a
    # wider KL trust region and smaller prediction/generator weights than the paper scale (see the train
    # README for why).
    train:
      iterations: 280
      save_interval: 70
      max_row: 2
      env:
        num_envs: 384
        observations: {noise: false}
        randomization: {pushes: false, joint_offsets: false}
        commands: {velocity_fraction: 0.7}
        reference_init: {probability: 0.2}
      ppo: {num_learning_epochs: 2, num_mini_batches: 3, desired_kl: 0.05, entropy_coef: 0.002}
      # L_pred is in reference-std units: c2 = 0.001 keeps its actor gradient near the surrogate's
      # (0.01 made it ~10x larger in a probe; both are logged as Loss/grad_norm_*).
      prediction: {loss_coef: 0.001}
      # A 20x stronger gradient penalty and a 5x slower discriminator keep the style reward informative
      # (mean over the 280 iterations 0.069, against 0.035 with w_gp 5 and lr 1e-4: train README).
      amp: {hidden_dims: [256, 128], loss_coef: 0.005, grad_penalty_coef: 20.0, learning_rate: 2.0e-5}
    # minutes on 2 cores: the rows the cpu run trained on, 4 episodes per cell, each corruption at one
    # strong level besides clean and the training noise
    evaluate: &cpu_evaluate
      protocol: {episodes: 4, rows: [0, 1, 2], num_envs: 108}
      noise: [clean, train, "gaussian:0.05", "dropout:0.1", "edge:0.6", "latency:100", "frozen:0.3", "blur:2",
              "pose:2", "stereo:0.02"]
      record_s: 4.0
    # `--to distill_eval` (teacher + student + evaluation) aims at <= 60 min on a quiet 2-core machine: 55:17 in
    # session 38 (train@teacher 1,619.3 s, distill 1,241.8 s, distill_eval 427.1 s; 70:56 for session 37's
    # profile, below). From a fresh clone it does not train train@parkourformer (an optional
    # dep) and evaluates two policies.
    # train@teacher: cpu_long's gait clock and reference cycle, actor and critic [256, 128, 64] with a small scan
    # CNN, no AMP (DAgger distils actions, not style), the 12 leg joints, episodes ending at 0.6 rad of tilt
    # or 0.6 m of pelvis height (the evaluations judge falls at 1.0 rad / 0.5 m) (distill_eval README, "A
    # cheaper teacher iteration", "Fewer driven joints"); R1's rewards (velocity_progress 2.0, heading rate
    # 3.0, yaw 0.5, alive 3), which walk to goals where the earlier profile stood (distill_eval README,
    # "R1"); the action std held at 0.5, then lowered to 0.25 over 460-680 (train README, "The action std":
    # +60% goals reached on R1's resume); stepping in place at amplitude 0.5 under a stand command; a
    # quarter of the velocity resamples (every 5-10 s) a stop, since the harness's goal mode stops at the
    # goal and 33 of E1's 37 arrivals then fell (distill_eval README, "Stops in the teacher's training":
    # harness successes 2 -> 7, goals 29 -> 39 of 108); the mirror for the last 120 iterations; and only
    # the two types the distill bar reads (rows 0-2 of rough_ground and climb_slope, row 0 flat): on all
    # nine the teacher's walk fell too often to keep 14 s of walking on after its goal (distill_eval
    # README, "The teacher on the bar's terrain": harness successes 16 -> 30 of 192, its student's 5 -> 51).
    # Timed session 30 on a slower machine: `--to distill_eval` 62:59 in all, train@teacher 2,410.2 s,
    # distill 1,037.2 s, distill_eval 307.0 s, over the 60 min; session 29's run of the same work took 58:09.
    # So since session 31 distill_eval sweeps 3 noise settings, not 5 (distill_eval README, "A margin on the
    # hour"): timed 59:16 in all (train@teacher 2,209.9 s, distill 1,091.3 s, distill_eval 231.1 s) on a
    # machine whose speed moved within the run. A teacher of 320 envs, not 384, timed 51:21 in all but fell to
    # 2 harness successes of 192 (30). Session 32 (the streamed harness, 180 episodes per run): 80:48 on a
    # machine 1.2-1.5x slower for the same teacher and distillation (train@teacher 3,223.7 s, distill 1,300.8
    # s, distill_eval 289.1 s; distill_eval README, "More episodes for the same minutes"). Session 33: on
    # MuJoCo's pyramidal friction cone (env.friction_cone) an iteration is 11-18% cheaper, but that teacher
    # reached 2 harness successes of 180 (16 here), so the teacher stays on the elliptic cone (distill_eval
    # README, "Pyramidal friction cones"). Session 34: 74:57 with a 200-iteration distillation (train@teacher
    # 3,218.6 s, the same teacher bit for bit; distill 964.1 s; distill_eval 280.9 s) on a machine as slow as
    # session 32's; distill is back at 300 iterations (below). Session 35: 6 PPO minibatches and 700 iterations
    # gave a cheaper teacher with more harness successes (23 of 180) and, with a 128-env distill, a 63:19 chain
    # whose student fell to 70-80% of it on slope (distill_eval README, "Six PPO minibatches"), so not kept.
    # Session 36: 256 envs with 6 minibatches, 680 iterations: 1,563.2 s, chains of 50:34 (distill 300) and
    # 58:52 (distill 400) on the slow machine, a teacher at 15 of 180 and students at 4-20 of 180 per
    # setting, 64% of it on slope with 144 episodes per type (distill_eval README, "A 256-env teacher"),
    # so not kept either. Session 37, the profile then (session 32's teacher) on a machine at session 31's benchmark speed: 70:56 in
    # all (train@teacher 2,831.4 s, distill 1,124.7 s, distill_eval 273.4 s), the outputs bit-identical
    # to sessions 32 and 34; its student holds the ratio on 144 episodes per type, seed-1 and seed-2
    # distillations' do not (distill_eval README, "The committed chain timed, and the distillation's seed").
    # Session 38: session 36's 256-env teacher (256 envs, 6 PPO minibatches, 680 iterations, the std lowered
    # over 460-680, the mirror from 560) with the distillation's learning rate lowered over its last 150
    # iterations: with 144 episodes per type its students of three seeds reach 110-135% of it on flat and
    # 109-124% on slope, and 56-89% on rough, where the teacher succeeds 9 times (distill_eval README, "A
    # learning rate that decays").
    train@teacher:
      iterations: 680
      save_interval: 50
      terrain_types: [rough_ground, climb_slope]
      symmetry: {augmentation: true, start_iteration: 560}
      ppo: {num_mini_batches: 6}
      env:
        num_envs: 256
        action_joints: [".*_hip_.*", ".*_knee_joint", ".*_ankle_.*"]
        terminations: {max_tilt: 0.6, min_base_height: 0.6}
        gait: {clock: true, period_s: 1.0, stance_fraction: 0.6, reference_clip: walk_1.0, stand_amplitude: 0.5}
        commands: {stop_fraction: 0.25, resample_s: [5.0, 10.0]}
        rewards: {gait_contact: 1.0, alive: 3.0, velocity_progress: 2.0, track_heading_rate: 3.0, track_ang_vel: 0.5}
      model:
        init_noise_std: 0.5
        max_noise_std: 0.5
        noise_std_schedule: [[460, 0.5], [680, 0.25]]
        actor_kwargs: {hidden_dims: [256, 128, 64], depth_encoder_cfg: {channels: [8, 16], strides: [2, 2]}}
        critic_hidden_dims: [256, 128, 64]
      amp: {enabled: false}
    # distill: 256 envs x 24 steps, 3.6-4.9 s per iteration on 2 cores (benchmarks/distill_iteration.py, sessions
    # 34-35); p anneals from 1 to 0 over the first 80. One optimiser step per rollout step (gradient_length 1: 24
    # per iteration, not 4's 6): the same forward and backward work, a behaviour loss at 150 what 4 reached at
    # ~250 (both ~0.03 by 280), and the student of session 32's teacher at 300 gave 23 harness successes of 180
    # (flat 13 / 60, rough 1 / 48, slope 20 / 48; gradient_length 4's: 20, 7 / 1 / 19). 200 iterations are not
    # enough (the timed session-34 run's model_199: 10 / 48 on slope against the teacher's 13; model_200: 18),
    # nor are 128 envs (7-10 of 180 on the same teacher; distill_eval README, "One optimiser step per rollout
    # step", "Six PPO minibatches").
    # The learning rate held at 1e-3 to 150, then lowered linearly to 1e-4 at 300: the final student is no
    # longer one sample of the checkpoint-to-checkpoint swing (seeds 1 and 2 of session 32's teacher: 24
    # and 30 harness successes of 372 at a constant rate, 59 and 63 with it; behaviour loss 0.035 -> 0.016;
    # distill_eval README, "A learning rate that decays").
    distill:
      iterations: 300
      num_envs: 256
      num_steps_per_env: 24
      gradient_length: 1
      learning_rate_schedule: [[150, 0.001], [300, 0.0001]]
      save_interval: 50
      teacher_prob: {anneal_iterations: 80}
    # teacher, student and parkourformer (if built), 3 noise settings each; the teacher renders no depth, so
    # it runs once for all three: 1 + 2 x 3 runs (1 + 3 without parkourformer). The evaluate stage and the
    # paper profile keep the full sweep. 16 episodes per cell on the two types the distill bar reads (4 on
    # the other seven): 180 episodes per run, which stream through the 108 env slots in 49 s for session 31's
    # 320-env student (the waves took 57 s for the 108 episodes of 4 per cell; distill_eval README, "More
    # episodes for the same minutes").
    # Since session 38, 48 per cell on those two types (144 per type, 372 episodes per run, ~+3 min): at
    # 5-15% success 16 per cell put the rough ratio on one or two of the teacher's episodes.
    distill_eval:
      protocol: {episodes: 4, type_episodes: {rough_ground: 48, climb_slope: 48}, rows: [0, 1, 2], num_envs: 108}
      noise: [clean, train, "latency:100"]
      record_s: 4.0
    # the cpu distill_eval protocol (rows 0-2, 4 episodes per cell) for all eight instances
    tables:
      protocol: {episodes: 4, rows: [0, 1, 2], num_envs: 108}
    motion_retarget: &cpu_motion_retarget
      procedural: {duration_s: 16.0, stair_count: 8}
      min_kept_s: 120.0
      require_all_kinds: true
  # The cpu profile with the gait clock and the reference cycle (train README, "A gait clock and a
  # reference cycle"), trained long enough to walk, with an informative style reward (train README, "AMP
  # that informs while it walks"): one uninterrupted run of this config, 800 iterations, 2 h 9 min of
  # training on 2 cores (9.7 s per iteration): mean action, rows 0-1, survival 100 / 100 / 94% on flat /
  # rough / slope, speed_ratio 0.67 / 0.52 / 0.51, tracking 0.71 / 0.58 / 0.54; D's accuracy 0.81 and the
  # style reward 0.334 on average over the run. max_accuracy keeps D from saturating; the style reward
  # weight and the generator term are lowered so that the informative D does not cost the walking.
  # The bundle gate is not measured for this policy (the earlier saturated-D policy's bundle tripped the
  # runtime's joint-limit check under 0.5 m/s, so deploy publishes a failed gate marked as such).
  cpu_long:
    motion_retarget: *cpu_motion_retarget
    train:
      iterations: 800
      save_interval: 100
      max_row: 2
      env:
        num_envs: 384
        observations: {noise: false}
        randomization: {pushes: false, joint_offsets: false}
        commands: {velocity_fraction: 0.7}
        reference_init: {probability: 0.2}
        gait: {clock: true, period_s: 1.0, stance_fraction: 0.6, reference_clip: walk_1.0}
        rewards: {gait_contact: 1.0}
      ppo: {num_learning_epochs: 2, num_mini_batches: 3, desired_kl: 0.05, entropy_coef: 0.002}
      prediction: {loss_coef: 0.001}
      amp: {hidden_dims: [256, 128], loss_coef: 0.001, grad_penalty_coef: 20.0, learning_rate: 2.0e-5,
            max_accuracy: 0.8, style_reward_weight: 0.1}
    evaluate: *cpu_evaluate
    deploy:
      require_sim2sim: false
      gate: {command: [0.5, 0.0, 0.0]}
  paper:
    motion_retarget:
      procedural:
        duration_s: 30.0
        stair_count: 10
        walk_speeds: [0.5, 0.8, 1.1, 1.4]
        turn_rates: [0.3, 0.6, -0.3, -0.6]
        jog_speeds: [1.8, 2.0]
      min_kept_s: 300.0
      require_all_kinds: true
    terrain_gen: {num_rows: 10, num_cols: 9, tile_size: 8.0, resolution: 0.05}
    # The paper's scale (Sec. 4.1): 4096 envs, 30k iterations, on a GPU with MuJoCo-Warp.
    train:
      iterations: 30000
      save_interval: 500
      device: cuda
      env: {num_envs: 4096, backend: warp, device: cuda}
    # DAgger on the GPU: the teacher's warp env with depth on, 4096 envs
    distill: {device: cuda, num_envs: 4096, iterations: 3000, save_interval: 500, teacher_prob: {anneal_iterations: 1000}}
    # >= 256 episodes per cell (Sec. 4), a 3-level sweep of every corruption (the same for both harness stages)
    evaluate: &paper_eval
      protocol: {episodes: 256, num_envs: 4096}
      noise: [clean, train, "gaussian:0.02", "gaussian:0.05", "gaussian:0.1", "dropout:0.05", "dropout:0.1",
              "dropout:0.2", "edge:0.3", "edge:0.6", "edge:0.9", "latency:40", "latency:100", "latency:150",
              "frozen:0.1", "frozen:0.3", "frozen:0.5", "blur:1", "blur:2", "blur:3", "pose:1", "pose:2", "pose:3",
              "stereo:0.01", "stereo:0.02", "stereo:0.05"]
      record_episodes: 2
    distill_eval: *paper_eval
    tables:
      protocol: {episodes: 256, num_envs: 4096}
