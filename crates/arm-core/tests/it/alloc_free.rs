//! Proof of "no allocation": a counting global allocator, armed per thread, around the
//! hot paths. (The crate itself is `#![no_std]` without `alloc`, so it cannot allocate
//! directly; this also catches a dependency that would.)

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use arm_core::circle::{Circle, circle_configurations};
use arm_core::ik::{Branch, TipTarget, ik_all, ik_branch, ik_closest};
use arm_core::jacobian::{
    condition_number, inverse_velocity, jacobian_camera, jacobian_stylus, manipulability,
    singular_values, static_torques_tip_force, task_jacobian,
};
use arm_core::{ArmModel, Joints, forward};
use nalgebra::Vector3;

struct Counting;

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ARMED.with(Cell::get) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if ARMED.with(Cell::get) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Number of heap allocations that `f` makes on this thread.
pub fn count_allocs<F: FnOnce()>(f: F) -> usize {
    COUNT.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    f();
    ARMED.with(|a| a.set(false));
    COUNT.with(Cell::get)
}

#[test]
fn the_counter_sees_an_allocation() {
    let n = count_allocs(|| {
        let v = std::hint::black_box(vec![1u8; 64]);
        drop(v);
    });
    assert_eq!(n, 1);
}

#[test]
fn kinematics_do_not_allocate() {
    let m = ArmModel::dtu();
    let q = Joints::new(0.2, 1.4, -1.6, 0.2);
    let mut path = [Joints::zeros(); 37];
    let n = count_allocs(|| {
        let k = forward(&m, std::hint::black_box(&q));
        let js = jacobian_stylus(&m, &k);
        let jc = jacobian_camera(&m, &k);
        let _ = std::hint::black_box(task_jacobian(&m, &k));
        let _ = std::hint::black_box(singular_values(&js));
        let _ = std::hint::black_box(condition_number(&jc));
        let _ = std::hint::black_box(manipulability(&js));
        let _ = std::hint::black_box(inverse_velocity(
            &m,
            &k,
            &Vector3::new(0.0, -0.003, 0.0),
            0.0,
        ));
        let _ = std::hint::black_box(static_torques_tip_force(
            &m,
            &k,
            &Vector3::new(0.0, 0.0, -1.0),
        ));
        let t = TipTarget::new(0.15, 0.0, 0.12, 0.0);
        let _ = std::hint::black_box(ik_all(&m, &t));
        let _ = std::hint::black_box(ik_branch(&m, &t, Branch::FRONT_UP));
        let _ = std::hint::black_box(ik_closest(&m, &t, &q));
        let _ = std::hint::black_box(ik_all(&m, &TipTarget::new(1.0, 0.0, 0.0, 0.0)));
        let _ = circle_configurations(&m, &Circle::dtu(), 0.0, Branch::FRONT_UP, &mut path);
    });
    assert_eq!(n, 0, "arm-core allocated {n} times");
    assert!(path[36].norm() > 0.0);
}
