//! The hot paths the control loop calls every cycle allocate nothing once their buffers
//! exist: counted by a global allocator wrapper in this test binary.

mod hands_common;
use hands_common as common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use tendon::solve::{self, Equilibrium, Forward, PretensionedLengths, ReachTarget, SimultaneousOptions};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_in(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    f();
    ALLOCATIONS.load(Ordering::SeqCst) - before
}

#[test]
fn forward_simultaneous_and_reach_do_not_allocate() {
    for name in common::SHIPPED {
        let hand = common::load(name);
        let pose = hand.pose("pinch").unwrap_or(hand.pose("fist").unwrap()).to_vec();
        let mut forward = Forward::new(&hand);
        let mut lengths = vec![0.0; hand.tendon_count()];
        let mut cmd = PretensionedLengths::new(&hand);
        let plan = solve::Pretension { target_n: 5.0, floor_n: 0.0, slack_mm: 1.0 };
        solve::lengths_for_pose_with(&hand, &pose, &plan, &mut cmd).unwrap();
        let mut eq = Equilibrium::new(&hand);
        eq.joints_rad.copy_from_slice(&pose);
        let options = SimultaneousOptions::default();
        let target = ReachTarget::position(solve::fingertip(&hand, 0, &pose).unwrap());
        let mut q = hand.rest_pose();
        let rest = hand.rest_pose();
        let n = allocations_in(|| {
            solve::forward(&hand, &pose, &mut forward).unwrap();
            solve::tendon_lengths(&hand, &pose, &mut lengths).unwrap();
            solve::solve_lengths(&hand, &cmd.lengths_mm, &options, &mut eq).unwrap();
            // From rest: many iterations, Newton steps with the paths' curvature among them.
            eq.joints_rad.copy_from_slice(&rest);
            solve::solve_lengths(&hand, &cmd.lengths_mm, &options, &mut eq).unwrap();
            solve::reach(&hand, 0, &target, &mut q).unwrap();
        });
        assert_eq!(n, 0, "{name}: {n} allocations");
    }
}
