"""Running stock lerobot-train from tests."""


def lerobot_train(dataset, out, *extra: str, steps: int = 20, batch_size: int = 8, timeout: int = 600):
    """Stock ``lerobot-train --policy.type=lcil`` on a dataset; returns the finished process."""
    import subprocess
    import sys
    from pathlib import Path

    return subprocess.run(
        [
            str(Path(sys.executable).parent / "lerobot-train"),
            "--policy.type=lcil",
            f"--dataset.repo_id=lcil/{Path(dataset).name}",
            f"--dataset.root={dataset}",
            "--dataset.video_backend=pyav",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            f"--steps={steps}",
            f"--batch_size={batch_size}",
            "--num_workers=0",
            f"--save_freq={steps}",
            "--wandb.enable=false",
            f"--output_dir={out}",
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
