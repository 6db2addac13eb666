"""The ``speed:`` switches change speed, not results.

- ``channels_last``: the loss and every gradient of one forward / backward pass at the same
  weights equal those of the NCHW pass up to float rounding (loss relative 1e-5; the whole
  gradient vector within relative L2 1e-2: oneDNN picks other convolution and GroupNorm kernels
  for NHWC, which sum in another order; single backbone weights differ by up to 1.3 % of their
  tensor's largest gradient, a float32 sum over every pixel of the batch, which is why the
  check is on the whole vector and the switch stays off by default);
- ``fused_optimizer``: one AdamW step from the same weights and gradients gives the same weights
  (absolute 1e-6; the fused kernel sums in another order);
- both: three training steps give losses equal within relative 2e-3. Not tighter: AdamW divides
  each gradient by its own running magnitude, so a gradient that is float noise around 0 (e.g.
  +1e-12 vs -1e-12) moves its weight by +-lr either way, and those weights then differ by up to
  2 lr per step while the loss stays put. A real change (another learning rate, a transposed
  image) moves these losses by > 1e-2.
"""

from __future__ import annotations

import pytest
import torch

from plot_train.train.config import config_from_dict

from .conftest import TINY_MODEL


def _cfg(root, **speed):
    return config_from_dict({"seed": 0, "model": dict(TINY_MODEL, num_classes=1),
                             "data": {"root": str(root), "train_split": "all", "val_split": "all",
                                      "resolution": [128, 64], "classes": ["Car"], "batch_size": 4, "num_workers": 0},
                             "optim": {"lr": 2e-4}, "speed": speed})


def _module(cfg):
    from lightning.pytorch import seed_everything

    from plot_train.train.build import build_module

    seed_everything(0, verbose=False)
    return build_module(cfg).train()


def _steps(cfg, batch, n: int = 3) -> list[float]:
    module = _module(cfg)
    opt = module.configure_optimizers()["optimizer"]
    losses = []
    for _ in range(n):
        _, out = module._losses(batch)
        opt.zero_grad()
        out.total.backward()
        opt.step()
        losses.append(float(out.total.detach()))
    return losses


@pytest.fixture(scope="module")
def batch(synthetic_kitti):
    from plot_train.train.build import build_datamodule

    dm = build_datamodule(_cfg(synthetic_kitti))
    dm.setup("fit")
    return next(iter(dm.train_dataloader()))


def test_channels_last_gives_the_same_loss_and_gradients(synthetic_kitti, batch):
    got = {}
    for on in (False, True):
        module = _module(_cfg(synthetic_kitti, channels_last=on))
        _, out = module._losses(batch)
        out.total.backward()
        got[on] = (float(out.total), {k: p.grad.clone() for k, p in module.named_parameters() if p.grad is not None})
    (loss_off, g_off), (loss_on, g_on) = got[False], got[True]
    assert loss_on == pytest.approx(loss_off, rel=1e-5)
    assert g_on.keys() == g_off.keys()
    diff = torch.cat([(g_on[k] - g).flatten() for k, g in g_off.items()]).norm()
    rel = float(diff / torch.cat([g.flatten() for g in g_off.values()]).norm())
    print(f"channels_last: relative L2 difference of the whole gradient {rel:.2e}")
    assert rel < 1e-2, rel


def test_fused_optimizer_takes_the_same_step(synthetic_kitti, batch):
    states = []
    for on in (False, True):
        module = _module(_cfg(synthetic_kitti, fused_optimizer=on))
        opt = module.configure_optimizers()["optimizer"]
        assert opt.defaults["fused"] is (True if on else None)
        _, out = module._losses(batch)
        out.total.backward()
        opt.step()
        states.append({k: v.detach().clone() for k, v in module.state_dict().items()})
    assert max(float((states[0][k] - states[1][k]).abs().max()) for k in states[0]) < 1e-6


@pytest.mark.parametrize("switch", ["channels_last", "fused_optimizer"])
def test_a_few_steps_give_the_same_losses(synthetic_kitti, batch, switch):
    off = _steps(_cfg(synthetic_kitti), batch)
    on = _steps(_cfg(synthetic_kitti, **{switch: True}), batch)
    assert off[-1] < off[0]  # the steps train (else equal losses would say little)
    assert on == pytest.approx(off, rel=2e-3), (on, off)


def test_channels_last_reaches_the_backbone(synthetic_kitti):
    module = _module(_cfg(synthetic_kitti, channels_last=True))
    assert module.model.backbone.stem[0].weight.is_contiguous(memory_format=torch.channels_last)
    feats = module.model.backbone(torch.randn(1, 3, 64, 128))
    assert all(f.is_contiguous(memory_format=torch.channels_last) for f in feats)


def test_speed_flags_override_the_config():
    import argparse

    from plot_train.train.arguments import add_override_arguments, apply_overrides

    p = argparse.ArgumentParser()
    add_override_arguments(p)
    cfg = apply_overrides(config_from_dict({}), p.parse_args(["--channels-last", "on", "--fused-optimizer", "off"]))
    assert cfg.speed.channels_last and not cfg.speed.fused_optimizer
    with pytest.raises(SystemExit):
        p.parse_args(["--channels-last", "maybe"])


@pytest.mark.slow
def test_dataloader_workers_give_the_same_training_batches(synthetic_kitti, tmp_path, monkeypatch):
    """``data.num_workers`` > 0 (the data set's decode / augmentation / targets off the main process)
    trains on exactly the batches of ``num_workers`` 0, in every epoch: the shuffle order comes from
    the loader's seeded generator in the main process (``EpochPermutation``: the same draws however
    far workers prefetch) and each augmentation draw from (seed, epoch, index); Lightning calls
    ``on_train_epoch_start`` (which sets the epoch) before it forks the epoch's workers. And the
    order is the one that ``RandomSampler`` (``shuffle=True``, before this sampler) gave without
    workers, so earlier runs keep their data order."""
    import dataclasses

    import lightning as L

    from plot_train.train import datamodule
    from plot_train.train.build import build_datamodule, build_module, build_trainer

    class Record(L.Callback):
        def __init__(self) -> None:
            self.seen: list[tuple] = []

        def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
            self.seen.append((trainer.current_epoch, tuple(batch.frame_ids), batch.images.clone(),
                              [t.boxes.clone() for t in batch.targets]))

    def fit(workers: int) -> list[tuple]:
        cfg = _cfg(synthetic_kitti)
        cfg = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, batch_size=2, num_workers=workers),
                                  trainer=dataclasses.replace(cfg.trainer, max_epochs=2, check_val_every_n_epoch=3,
                                                              accelerator="cpu", devices="1"))
        L.seed_everything(0, verbose=False)
        trainer = build_trainer(cfg, tmp_path / f"w{workers}-{len(list(tmp_path.iterdir()))}", progress=False)
        rec = Record()
        trainer.callbacks.insert(0, rec)
        trainer.fit(build_module(cfg), datamodule=build_datamodule(cfg))
        return rec.seen

    runs = {w: fit(w) for w in (0, 1)}
    with monkeypatch.context() as m:
        m.setattr(datamodule, "EpochPermutation", lambda n, g: torch.utils.data.RandomSampler(range(n), generator=g))
        before = fit(0)
    assert [s[:2] for s in runs[0]] == [s[:2] for s in runs[1]] == [s[:2] for s in before] and len(runs[0]) == 4
    for (_, _, img0, box0), (_, _, img1, box1) in zip(runs[0], runs[1]):
        assert torch.equal(img0, img1)
        assert all(torch.equal(a, b) for a, b in zip(box0, box1))
    per_epoch = [{fid: img[i] for e, fids, img, _ in runs[0] if e == epoch for i, fid in enumerate(fids)}
                 for epoch in (0, 1)]
    # each epoch draws new augmentations of the same frames (else equal batches would say little)
    assert per_epoch[0].keys() == per_epoch[1].keys()
    assert any(not torch.equal(per_epoch[0][f], per_epoch[1][f]) for f in per_epoch[0])
