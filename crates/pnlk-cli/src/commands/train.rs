//! `pnlk train`.

use crate::progress;
use indicatif::ProgressBar;
use pnlk_lab::eval::angle::DataSpec;
use pnlk_train::classifier::{TrainClassifierSettings, train_classifier};
use pnlk_train::progress::Event;
use pnlk_train::settings::{
    EngineKind, PointNetMode, TrainLkSettings, read_json_or_toml, read_settings,
};
use pnlk_train::train::train_lk;
use std::path::PathBuf;

#[derive(clap::Subcommand)]
pub enum What {
    /// Train PointNetLK end to end (the unrolled LK loop) on the procedural shapes or
    /// ModelNet40.
    Lk(LkArgs),
    /// Pretrain PointNet as a classifier of the procedural families (its PointNet then
    /// initialises `train lk --init DIR/pointnet.safetensors`).
    Classifier(ClassifierArgs),
}

#[derive(clap::Args)]
#[command(
    after_help = "Writes into --out: config.json (the settings used), pointnet.safetensors (the PointNet of the \
best epoch, for `pnlk train lk --init`), classifier.bpk (the whole classifier, burn record) and log.csv. Every \
file is written atomically."
)]
pub struct ClassifierArgs {
    /// Settings (TOML or JSON; only the keys that change the defaults).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The run's folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Override: epochs.
    #[arg(long)]
    epochs: Option<usize>,
    /// Override: clouds per batch.
    #[arg(long)]
    batch_size: Option<usize>,
    /// Override: points per cloud.
    #[arg(long)]
    points: Option<usize>,
    /// Override: training shapes per family.
    #[arg(long)]
    shapes_per_family: Option<usize>,
    /// Override: the seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Where it runs: `cpu`, or `wgpu` in a build with `--features wgpu`.
    #[arg(long, default_value = "cpu")]
    device: String,
}

#[derive(clap::Args)]
#[command(
    after_help = "Writes into --out: config.json (the settings used, to repeat the run), best.safetensors \
and last.safetensors (pnlk models for `pnlk register --model`), log.csv (loss terms and validation per epoch), and \
the engine's state of the last epoch (the optimizer's moments), so --resume continues an interrupted run; a run killed \
at any moment loses at most the epoch in progress. Every file is written atomically."
)]
pub struct LkArgs {
    /// Settings (TOML or JSON; keys of config.json, only those that change the defaults).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The run's folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Continue the run in --out from its last finished epoch.
    #[arg(long)]
    resume: bool,
    /// Override: epochs in all.
    #[arg(long)]
    epochs: Option<usize>,
    /// Override: pairs per batch.
    #[arg(long)]
    batch_size: Option<usize>,
    /// Override: points per cloud.
    #[arg(long)]
    points: Option<usize>,
    /// Override: unrolled LK updates.
    #[arg(long)]
    iterations: Option<usize>,
    /// Override: training shapes per family.
    #[arg(long)]
    shapes_per_family: Option<usize>,
    /// Override: Adam's learning rate.
    #[arg(long)]
    learning_rate: Option<f64>,
    /// Override: the seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Override: the engine, `fused` (pnlk's CPU kernels, fast) or `burn` (burn autodiff,
    /// BatchNorm as the reference).
    #[arg(long)]
    engine: Option<EngineKind>,
    /// Override: start from this model (a classifier or PointNetLK checkpoint).
    #[arg(long, value_name = "FILE")]
    init: Option<PathBuf>,
    /// Override: `tune` trains the PointNet through the LK loop, `fixed` keeps the --init
    /// PointNet as it is (epochs only validate).
    #[arg(long)]
    pointnet: Option<PointNetMode>,
    /// Override: stop gradients at the Jacobian (PointNetLK Revisited).
    #[arg(long)]
    detach_jacobian: Option<bool>,
    /// Override: the weight of the feature term.
    #[arg(long)]
    feature_weight: Option<f64>,
    /// Override: the weight of a feature term at the truth (0: off).
    #[arg(long)]
    truth_feature_weight: Option<f64>,
    /// Override: the weight of the translation part of the pose term.
    #[arg(long)]
    translation_weight: Option<f64>,
    /// Override: train on rotations of up to this many degrees (0: the reference's twists).
    #[arg(long)]
    max_angle_deg: Option<f64>,
    /// Where the burn engine runs: `cpu`, or `wgpu` in a build with `--features wgpu` (the
    /// fused engine is CPU only).
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Override: halve the learning rate every this many epochs (0: never).
    #[arg(long)]
    halve_every: Option<usize>,
    /// Override: the shapes, `procedural` (pnlk's seen families), `partial` (the same, each
    /// template and source cut to what a sensor sees: the paper's 2.5-D data; settings key
    /// `partial`) or `modelnet40=DIR` (ModelNet40's first half of the categories, the `.off`
    /// tree or the HDF5 release; train split, validation on their test split).
    #[arg(long, value_name = "SPEC")]
    data: Option<String>,
}

pub fn run(w: What) -> anyhow::Result<()> {
    match w {
        What::Lk(a) => lk(a),
        What::Classifier(a) => classifier(a),
    }
}

/// Renders a run's events: the steps of each epoch as a progress bar (on a terminal), the
/// rest as lines on standard error.
fn reporter() -> impl FnMut(Event) {
    let mut bar: Option<(usize, ProgressBar)> = None;
    move |event: Event| {
        let line = match event {
            Event::Step {
                epoch,
                epochs,
                batch,
                batches,
                loss,
            } => {
                if bar.as_ref().is_none_or(|(e, _)| *e != epoch) {
                    if let Some((_, b)) = bar.take() {
                        b.finish_and_clear();
                    }
                    let b = progress::bar(batches, "batches");
                    b.set_prefix(format!("epoch {epoch}/{epochs}"));
                    bar = Some((epoch, b));
                }
                if let Some((_, b)) = &bar {
                    b.set_position(batch as u64);
                    b.set_message(format!("loss {loss:.4}"));
                }
                return;
            }
            Event::Resumed { epochs_done } => format!("resuming after epoch {epochs_done}"),
            Event::Skipped {
                epoch,
                batch,
                reason,
            } => format!("epoch {epoch}: batch {batch} skipped ({reason})"),
            Event::LkEpoch(e) => format!(
                "epoch {}: loss {:.4} (features {:.4}, pose {:.4}), validation success {:.0}%, median errors {:.2}° / {:.4}{}",
                e.epoch,
                e.loss,
                e.loss_features,
                e.loss_pose,
                100.0 * e.val_success,
                e.val_rotation_deg,
                e.val_translation,
                if e.val_failed > 0 {
                    format!(" ({} validation registrations failed)", e.val_failed)
                } else {
                    String::new()
                }
            ),
            Event::ClassifierEpoch(e) => format!(
                "epoch {}: loss {:.4}, train accuracy {:.0}%, validation accuracy {:.0}%",
                e.epoch,
                e.loss,
                100.0 * e.train_accuracy,
                100.0 * e.val_accuracy
            ),
        };
        match &bar {
            Some((_, b)) if !b.is_hidden() => b.println(line),
            _ => eprintln!("{line}"),
        }
    }
}

fn classifier(a: ClassifierArgs) -> anyhow::Result<()> {
    let mut s: TrainClassifierSettings = match &a.config {
        Some(p) => read_json_or_toml(p, &TrainClassifierSettings::new())?,
        None => TrainClassifierSettings::new(),
    };
    if let Some(v) = a.epochs {
        s.epochs = v;
    }
    if let Some(v) = a.batch_size {
        s.batch_size = v;
    }
    if let Some(v) = a.points {
        s.points = v;
    }
    if let Some(v) = a.shapes_per_family {
        s.shapes_per_family = v;
    }
    if let Some(v) = a.seed {
        s.seed = v;
    }
    let device = pnlk_train::training_device(&a.device)?;
    let log = train_classifier(&s, &a.out, &device, reporter())?;
    if let Some(e) = log
        .iter()
        .max_by(|x, y| x.val_accuracy.total_cmp(&y.val_accuracy))
    {
        println!(
            "trained {} epochs, {:.2} s per step; best validation accuracy {:.0}% (epoch {}); PointNet: {}",
            log.len(),
            e.step_seconds,
            100.0 * e.val_accuracy,
            e.epoch,
            a.out.join("pointnet.safetensors").display()
        );
    }
    Ok(())
}

fn lk(a: LkArgs) -> anyhow::Result<()> {
    let previous = a.out.join("config.json");
    let mut s = match (&a.config, a.resume && previous.is_file()) {
        (Some(p), _) => read_settings(p)?,
        (None, true) => read_settings(&previous)?,
        (None, false) => TrainLkSettings::new(),
    };
    if let Some(v) = a.epochs {
        s.epochs = v;
    }
    if let Some(v) = a.batch_size {
        s.batch_size = v;
    }
    if let Some(v) = a.points {
        s.points = v;
    }
    if let Some(v) = a.iterations {
        s.iterations = v;
    }
    if let Some(v) = a.shapes_per_family {
        s.shapes_per_family = v;
    }
    if let Some(v) = a.learning_rate {
        s.learning_rate = v;
    }
    if let Some(v) = a.seed {
        s.seed = v;
    }
    if let Some(v) = a.engine {
        s.engine = v;
    }
    if let Some(v) = a.init {
        s.init = Some(v.display().to_string());
    }
    if let Some(v) = a.pointnet {
        s.pointnet = v;
    }
    if let Some(v) = a.detach_jacobian {
        s.detach_jacobian = v;
    }
    if let Some(v) = a.feature_weight {
        s.feature_weight = v;
    }
    if let Some(v) = a.truth_feature_weight {
        s.truth_feature_weight = v;
    }
    if let Some(v) = a.translation_weight {
        s.translation_weight = v;
    }
    if let Some(v) = a.max_angle_deg {
        s.max_angle_deg = v;
    }
    if let Some(v) = a.halve_every {
        s.halve_every = v;
    }
    match a.data.as_deref() {
        None => {}
        Some("partial") => (s.modelnet40, s.partial) = (None, true),
        Some(spec) => match spec.parse::<DataSpec>() {
            Ok(DataSpec::Procedural) => (s.modelnet40, s.partial) = (None, false),
            Ok(DataSpec::ModelNet40(dir)) => s.modelnet40 = Some(dir.display().to_string()),
            _ => anyhow::bail!(
                "--data {spec}: training takes `procedural`, `partial` or `modelnet40=DIR`"
            ),
        },
    }
    let device = pnlk_train::training_device(&a.device)?;
    if a.device != "cpu" && s.engine != EngineKind::Burn {
        anyhow::bail!(
            "--device {} needs --engine burn (the fused engine runs on the CPU)",
            a.device
        );
    }
    let log = train_lk(&s, &a.out, a.resume, &device, reporter())?;
    if let Some(last) = log.last() {
        println!(
            "trained {} epochs: loss {:.4}, validation success {:.0}%, median rotation error {:.2}°, {:.2} s per step; best model: {}",
            last.epoch,
            last.loss,
            100.0 * last.val_success,
            last.val_rotation_deg,
            last.step_seconds,
            a.out.join("best.safetensors").display()
        );
    }
    Ok(())
}
