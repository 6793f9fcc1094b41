//! [`fmi2_variables!`]: the one declaration of an FMU's variables. Each entry names the
//! value-reference constant, the `Variable` the table holds and where the value lives in
//! the model, and the macro generates the three things that must agree: the `vr`
//! constants, the table and the [`crate::Variables`] accessors.

/// Declare an FMU's variables once.
///
/// ```ignore
/// twolink_fmi2::fmi2_variables! {
///     /// The plant's interface.
///     pub static VARIABLES: Plant;
///     TAU1 = 1 real("tau1") { .input().start(0.0) } field(tau[0]),
///     X_TIP = 7 real("x_tip") { .output() } computed(|m: &Plant| m.tip().0),
/// }
/// ```
///
/// `field(path)` maps the variable to `self.path` (read and written); `computed(f)`
/// reads `f(&model)` and is never written (the glue refuses to set outputs before a
/// model sees the call). An accessor asked for a value reference the declaration does
/// not list answers `None`/`false`, which the glue reports as an `fmi2Error`.
#[macro_export]
macro_rules! fmi2_variables {
    (
        $(#[$meta:meta])*
        $vis:vis static $table:ident: $model:ty;
        $(
            $konst:ident = $vr:literal $ty:ident($name:literal) { $($builder:tt)* }
                $kind:ident($($access:tt)+)
        ),+ $(,)?
    ) => {
        /// Value references, one constant per variable (from the declaration).
        pub mod vr {
            $(pub const $konst: $crate::ValueReference = $vr;)+
        }

        $(#[$meta])*
        $vis static $table: &[$crate::Variable] = &[
            $($crate::Variable::$ty($name, vr::$konst) $($builder)*),+
        ];

        impl $crate::Variables for $model {
            fn get_real(&self, r: $crate::ValueReference) -> Option<f64> {
                $($crate::__fmi2_get!(real, $ty, self, r, vr::$konst, $kind($($access)+));)+
                None
            }
            fn set_real(&mut self, r: $crate::ValueReference, value: f64) -> bool {
                $($crate::__fmi2_set!(real, $ty, self, r, value, vr::$konst, $kind($($access)+));)+
                false
            }
            fn get_integer(&self, r: $crate::ValueReference) -> Option<i32> {
                $($crate::__fmi2_get!(integer, $ty, self, r, vr::$konst, $kind($($access)+));)+
                None
            }
            fn set_integer(&mut self, r: $crate::ValueReference, value: i32) -> bool {
                $($crate::__fmi2_set!(integer, $ty, self, r, value, vr::$konst, $kind($($access)+));)+
                false
            }
            fn get_boolean(&self, r: $crate::ValueReference) -> Option<bool> {
                $($crate::__fmi2_get!(boolean, $ty, self, r, vr::$konst, $kind($($access)+));)+
                None
            }
            fn set_boolean(&mut self, r: $crate::ValueReference, value: bool) -> bool {
                $($crate::__fmi2_set!(boolean, $ty, self, r, value, vr::$konst, $kind($($access)+));)+
                false
            }
            fn get_string(&self, r: $crate::ValueReference) -> Option<String> {
                $($crate::__fmi2_get!(string, $ty, self, r, vr::$konst, $kind($($access)+));)+
                None
            }
            fn set_string(&mut self, r: $crate::ValueReference, value: &str) -> bool {
                $($crate::__fmi2_set!(string, $ty, self, r, value, vr::$konst, $kind($($access)+));)+
                false
            }
        }
    };
}

/// One getter clause of [`fmi2_variables!`]: expands only for the accessor's own type.
#[doc(hidden)]
#[macro_export]
macro_rules! __fmi2_get {
    (real, real, $s:tt, $r:ident, $k:path, $kind:ident($($a:tt)+)) => {
        $crate::__fmi2_get!(@ $s, $r, $k, $kind($($a)+))
    };
    (integer, integer, $s:tt, $r:ident, $k:path, $kind:ident($($a:tt)+)) => {
        $crate::__fmi2_get!(@ $s, $r, $k, $kind($($a)+))
    };
    (boolean, boolean, $s:tt, $r:ident, $k:path, $kind:ident($($a:tt)+)) => {
        $crate::__fmi2_get!(@ $s, $r, $k, $kind($($a)+))
    };
    (string, string, $s:tt, $r:ident, $k:path, $kind:ident($($a:tt)+)) => {
        $crate::__fmi2_get!(@ $s, $r, $k, $kind($($a)+))
    };
    (@ $s:tt, $r:ident, $k:path, field($($place:tt)+)) => {
        if $r == $k {
            return Some(::std::clone::Clone::clone(&$s.$($place)+));
        }
    };
    (@ $s:tt, $r:ident, $k:path, computed($get:expr)) => {
        if $r == $k {
            return Some(($get)($s));
        }
    };
    ($want:ident, $other:ident, $($rest:tt)*) => {};
}

/// One setter clause of [`fmi2_variables!`]: expands only for a `field` of the
/// accessor's own type.
#[doc(hidden)]
#[macro_export]
macro_rules! __fmi2_set {
    (string, string, $s:tt, $r:ident, $v:ident, $k:path, field($($place:tt)+)) => {
        if $r == $k {
            $s.$($place)+ = $v.to_owned();
            return true;
        }
    };
    ($t:ident, $t2:ident, $s:tt, $r:ident, $v:ident, $k:path, field($($place:tt)+)) => {
        $crate::__fmi2_set!(@ $t, $t2, $s, $r, $v, $k, $($place)+)
    };
    (@ real, real, $s:tt, $r:ident, $v:ident, $k:path, $($place:tt)+) => {
        $crate::__fmi2_set!(@@ $s, $r, $v, $k, $($place)+)
    };
    (@ integer, integer, $s:tt, $r:ident, $v:ident, $k:path, $($place:tt)+) => {
        $crate::__fmi2_set!(@@ $s, $r, $v, $k, $($place)+)
    };
    (@ boolean, boolean, $s:tt, $r:ident, $v:ident, $k:path, $($place:tt)+) => {
        $crate::__fmi2_set!(@@ $s, $r, $v, $k, $($place)+)
    };
    (@@ $s:tt, $r:ident, $v:ident, $k:path, $($place:tt)+) => {
        if $r == $k {
            $s.$($place)+ = $v;
            return true;
        }
    };
    ($($rest:tt)*) => {};
}
