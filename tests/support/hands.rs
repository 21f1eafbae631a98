//! The shipped hands, loaded by name.

use crate::support::paths::repo_path;
use tendon::hand::Hand;

pub const SHIPPED: [&str; 3] = ["test-finger.ron", "robot-hand.ron", "human.ron"];

/// A shipped hand by file name (`hands/<name>`).
pub fn load(name: &str) -> Hand {
    Hand::load(repo_path(&format!("hands/{name}"))).unwrap()
}
