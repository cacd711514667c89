//! `tempdata bench encoder`: images per second through the pixel encoders, forward and backward
//! (what one update of a pixel agent pays per image), and the reference encoder built from
//! candle's own `conv2d` on the same batch, for the ratio.

use std::time::Instant;

use candle_core::{Device, Tensor, Var};
use clap::Args;
use serde::Serialize;

use tempdata::nn::{EncoderKind, ImageShape, ParamStore, PixelEncoder};

#[derive(Debug, Args)]
pub struct EncoderBenchArgs {
    /// Images per batch.
    #[arg(long, default_value_t = 64)]
    batch: usize,
    /// Channels per image (6: an observation and a goal stacked, as the flat agents feed them).
    #[arg(long, default_value_t = 6)]
    channels: usize,
    /// Timed batches per measurement (after one warm-up batch).
    #[arg(long, default_value_t = 5)]
    batches: usize,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct EncoderBench {
    encoder: String,
    batch: usize,
    forward_images_per_s: f64,
    train_images_per_s: f64,
}

/// Seconds per batch of `run` (mean over `batches`, after a warm-up).
fn time_per_batch(
    batches: usize,
    mut run: impl FnMut() -> candle_core::Result<()>,
) -> candle_core::Result<f64> {
    run()?;
    let t = Instant::now();
    for _ in 0..batches {
        run()?;
    }
    Ok(t.elapsed().as_secs_f64() / batches.max(1) as f64)
}

/// The reference encoder on candle's NCHW `conv2d` (`SAME` as one row/column of zeros after).
fn candle_reference(x: &Tensor, kernels: &[Var], dense: &Var) -> candle_core::Result<Tensor> {
    let mut h = (x / 255.0)?;
    for k in kernels {
        h = h
            .pad_with_zeros(2, 0, 1)?
            .pad_with_zeros(3, 0, 1)?
            .conv2d(k.as_tensor(), 0, 2, 1, 1)?
            .gelu()?;
    }
    h.flatten_from(1)?.matmul(dense.as_tensor())
}

pub fn run(args: EncoderBenchArgs) -> anyhow::Result<()> {
    let dev = Device::Cpu;
    let image = ImageShape {
        height: 64,
        width: 64,
        channels: args.channels,
    };
    let x = Tensor::rand(0f32, 255.0, (args.batch, image.len()), &dev)?;
    let mut results = Vec::new();
    let mut record = |name: &str, fwd: f64, train: f64| {
        results.push(EncoderBench {
            encoder: name.into(),
            batch: args.batch,
            forward_images_per_s: args.batch as f64 / fwd,
            train_images_per_s: args.batch as f64 / train,
        });
    };
    for kind in [EncoderKind::Conv, EncoderKind::ImpalaSmall] {
        let mut store = ParamStore::new(dev.clone(), 0);
        let enc = PixelEncoder::new(&mut store, "enc", kind, image, 0)?;
        let fwd = time_per_batch(args.batches, || enc.forward(&x, None).map(|_| ()))?;
        let train = time_per_batch(args.batches, || {
            enc.forward(&x, None)?
                .sqr()?
                .mean_all()?
                .backward()
                .map(|_| ())
        })?;
        record(&format!("{kind:?}"), fwd, train);
    }
    let nchw = x
        .reshape((args.batch, 64, 64, args.channels))?
        .permute((0, 3, 1, 2))?
        .contiguous()?;
    let mut c = args.channels;
    let kernels: Vec<Var> = [32, 64, 128]
        .into_iter()
        .map(|o| {
            let k = Var::from_tensor(&Tensor::randn(0f32, 0.1, (o, c, 3, 3), &dev)?);
            c = o;
            k
        })
        .collect::<candle_core::Result<_>>()?;
    let dense = Var::from_tensor(&Tensor::randn(0f32, 0.01, (8 * 8 * 128, 1024), &dev)?)?;
    let fwd = time_per_batch(args.batches, || {
        candle_reference(&nchw, &kernels, &dense).map(|_| ())
    })?;
    let train = time_per_batch(args.batches, || {
        candle_reference(&nchw, &kernels, &dense)?
            .sqr()?
            .mean_all()?
            .backward()
            .map(|_| ())
    })?;
    record("Conv (candle conv2d)", fwd, train);

    if args.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    println!(
        "{:<22} {:>6} {:>16} {:>16}",
        "encoder", "batch", "forward img/s", "fwd+bwd img/s"
    );
    for r in &results {
        println!(
            "{:<22} {:>6} {:>16.0} {:>16.0}",
            r.encoder, r.batch, r.forward_images_per_s, r.train_images_per_s
        );
    }
    let ratio = results[0].train_images_per_s / results[2].train_images_per_s;
    println!("patch-GEMM Conv vs candle conv2d, forward+backward: {ratio:.2}x");
    Ok(())
}
