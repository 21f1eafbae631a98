//! `tendon type "TEXT"`: the paper's typing hand. Plans the keystrokes (finger per key,
//! fingertip IK per key, keys out of reach reported), then, with `--port`, types them on
//! the bus as one trajectory through the control loop.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use tendon::control::keyboard::{KeyboardLayout, StrokeTiming, TypingPlan};
use tendon::control::run::Controller;
use tendon::control::typing;
use tendon::hand::Hand;

use crate::cli::r#move::LoopArgs;
use crate::cli::BusOptions;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The text to type.
    pub text: String,
    /// The hand description (RON).
    #[arg(long)]
    pub hand: PathBuf,
    /// Serial port of the bus; without it the plan is printed and nothing moves.
    #[arg(long)]
    pub port: Option<String>,
    /// Baud rate in bit/s.
    #[arg(long, default_value_t = 1_000_000)]
    pub baud: u32,
    /// The keyboard layout (RON, key positions in the hand's frame).
    #[arg(long, default_value = "keyboards/qwerty.ron")]
    pub layout: PathBuf,
    #[command(flatten)]
    pub loop_args: LoopArgs,
}

/// Prints the per-key plan and the keys left out.
pub fn print_plan(hand: &Hand, plan: &TypingPlan) {
    for s in &plan.strokes {
        println!("{s}");
    }
    for k in &plan.skipped {
        println!("not typed: {k}");
    }
    if hand.wrist.is_none() && !plan.skipped.is_empty() {
        println!("(hand `{}` has no wrist: keys out of a finger's reach stay out of reach)", hand.name);
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let hand = crate::cli::solve::load(&args.hand)?;
    let layout =
        KeyboardLayout::load(&args.layout).with_context(|| format!("loading {}", args.layout.display()))?;
    let plan = typing::plan_text(&hand, &layout, &args.text, &StrokeTiming::default())?;
    print_plan(&hand, &plan);
    let Some(port) = &args.port else {
        println!("plan only (no --port): {:.2} s of typing", plan.duration_s);
        return Ok(ExitCode::SUCCESS);
    };
    let bus = BusOptions { port: port.clone(), baud: args.baud, protocol: 2 };
    let measured = args.loop_args.measured(&hand)?;
    let mut log = crate::cli::r#move::log_observer(&hand, args.loop_args.log.as_ref())?;
    let mut client = crate::cli::r#move::open(&bus, args.loop_args.return_delay_us)?;
    let mut controller = Controller::start(&mut client, &hand, &measured, args.loop_args.options())?;
    controller.set_stop_flag(tendon::control::interrupt::install_sigint());
    let (trajectory, _) = typing::typing_trajectory(&hand, &plan, controller.estimate_rad(), 1.0)?;
    let result = controller.run(&mut client, &trajectory, &mut |v| match log.as_mut() {
        Some(l) => crate::cli::r#move::write_row(l, v),
        None => Ok(()),
    });
    if let Some(l) = log.as_mut() {
        l.flush()?;
    }
    if result.is_err() {
        for n in controller.take_notices() {
            eprintln!("note: {n}");
        }
    }
    crate::cli::r#move::report(&hand, result)
}
