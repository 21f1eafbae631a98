//! `tendon type "TEXT"`: the paper's typing hand. Plans the keystrokes (finger per key,
//! fingertip IK per key, keys out of reach reported), then, with `--port`, types them on
//! the bus as one trajectory through the control loop.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use tendon::control::keyboard::{Assignment, KeyboardLayout, Side, StrokeTiming, TypingPlan, TypingSummary};
use tendon::control::{loss, typing};
use tendon::hand::Hand;

use super::common::HandArg;
use super::drive::{drive, LoopArgs};
use super::{exit, BusOptions};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The text to type.
    pub text: String,
    #[command(flatten)]
    pub hand: HandArg,
    /// Serial port of the bus; without it the plan is printed and nothing moves.
    #[arg(long)]
    pub port: Option<String>,
    /// Baud rate in bit/s: a rate Dynamixel servos can be set to.
    #[arg(long, default_value_t = 1_000_000)]
    pub baud: u32,
    /// The keyboard layout (RON, key positions in the hand's frame).
    #[arg(long, default_value = "keyboards/qwerty.ron")]
    pub layout: PathBuf,
    /// Which finger takes each key: `nearest` (the finger nearest it sideways, reach
    /// checked and reported), `reach` (the nearest finger that reaches it), `touch` (the
    /// right hand's touch-typing fingers; the other hand's keys reported).
    #[arg(long, value_enum, default_value_t = AssignArg::Nearest)]
    pub assign: AssignArg,
    /// Muscle loss: plan as if these tendons pulled nothing (names separated by commas),
    /// on what the others still hold; the keys the loss costs are marked. Plan only.
    #[arg(long, value_delimiter = ',', conflicts_with = "port")]
    pub without: Vec<String>,
    /// Print the plan and stop (the same as leaving out --port).
    #[arg(long, conflicts_with = "port")]
    pub plan_only: bool,
    #[command(flatten)]
    pub loop_args: LoopArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AssignArg {
    Nearest,
    Reach,
    Touch,
}

impl AssignArg {
    pub fn assignment(self) -> Assignment {
        match self {
            AssignArg::Nearest => Assignment::OneHandByPosition,
            AssignArg::Reach => Assignment::OneHandWithinReach,
            AssignArg::Touch => Assignment::TouchTyping { hand: Side::Right },
        }
    }
}

/// Prints the per-key plan and the keys left out.
pub fn print_plan(hand: &Hand, plan: &TypingPlan) {
    for s in &plan.strokes {
        let wrist = if typing::stroke_uses_wrist(hand, s) { "  (wrist moved)" } else { "" };
        println!("{s}{wrist}");
    }
    for k in &plan.skipped {
        println!("not typed: {k}");
    }
    if hand.wrist.is_none() && !plan.skipped.is_empty() {
        println!("(hand `{}` has no wrist: keys out of a finger's reach stay out of reach)", hand.name);
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let hand = args.hand.load()?;
    // Every argument is checked before anything is planned or the port opened.
    let bus = args.port.as_ref().map(|port| BusOptions { port: port.clone(), baud: args.baud, protocol: 2 });
    args.loop_args.check(&hand)?;
    if let Some(bus) = &bus {
        bus.check()?;
        args.loop_args.check_on_bus(&hand, bus)?;
    }
    let layout =
        KeyboardLayout::load(&args.layout).with_context(|| format!("loading {}", args.layout.display()))?;
    let timing = StrokeTiming::default();
    let assignment = args.assign.assignment();
    let (plan, lost) = if args.without.is_empty() {
        (typing::plan_text_with(&hand, &layout, &args.text, &timing, assignment)?, Vec::new())
    } else {
        let l = loss::plan_text_without(&hand, &layout, &args.text, &timing, assignment, &args.without)?;
        println!("without {}: planned on what the other tendons still hold", args.without.join(", "));
        (l.plan, l.lost)
    };
    print_plan(&hand, &plan);
    let chars: Vec<char> = args.text.chars().collect();
    for &i in &lost {
        println!("lost with the muscles: character {i} ({:?}), typed by the intact hand", chars[i]);
    }
    let summary = plan.summary();
    if summary.typed == 0 {
        // Nothing to type: the bus is not touched.
        anyhow::bail!("{summary}");
    }
    let Some(bus) = bus else {
        println!("plan only (no --port): {:.2} s of typing", plan.duration_s);
        return Ok(untyped(&summary, ExitCode::SUCCESS));
    };
    let plan_run = |controller: &crate::cli::drive::LoopController<'_, '_>| {
        Ok(typing::typing_trajectory(&hand, &plan, controller.estimate_rad(), 1.0)?.0)
    };
    drive(&hand, &bus, &args.loop_args, plan_run, |_, _, _| untyped(&summary, ExitCode::SUCCESS))
}

/// `done`, unless keys were left untyped: then the summary, and the exit status of a target
/// not reached.
fn untyped(summary: &TypingSummary, done: ExitCode) -> ExitCode {
    if summary.complete() {
        println!("{summary}");
        return done;
    }
    eprintln!("not all typed: {summary}");
    ExitCode::from(exit::NOT_REACHED)
}

#[cfg(test)]
mod tests {
    use super::AssignArg;
    use crate::cli::test_support::*;

    #[test]
    fn type_takes_an_assignment_and_defaults_to_the_nearest_finger() {
        let t =
            Cli::try_parse_from(["tendon", "type", "hi", "--hand", "h.ron", "--assign", "reach"]).unwrap();
        assert!(matches!(t.command, Command::Type(ref a) if a.assign == AssignArg::Reach));
        let t = Cli::try_parse_from(["tendon", "type", "hi", "--hand", "h.ron"]).unwrap();
        assert!(matches!(t.command, Command::Type(ref a) if a.assign == AssignArg::Nearest));
        // The library's summary names assignments as this option does.
        for a in [AssignArg::Nearest, AssignArg::Reach, AssignArg::Touch] {
            use clap::ValueEnum;
            assert_eq!(a.to_possible_value().unwrap().get_name(), a.assignment().name());
        }
        assert!(
            Cli::try_parse_from(["tendon", "type", "hi", "--hand", "h.ron", "--assign", "wrist"]).is_err()
        );
    }
}
