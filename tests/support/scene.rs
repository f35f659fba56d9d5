//! Seeded ground-truth scenes: known K, plane (n*, d*), 3-D points and the paper's
//! optimal camera path, projected. Everything the tests compare against comes from here,
//! never from the code under test.

use nalgebra::Rotation3;
use nalgebra::{Matrix3, Vector3};

/// e^[r], from nalgebra (independent of the code under test).
fn exp_so3(r: &Vector3<f64>) -> Matrix3<f64> {
    Rotation3::new(*r).into_inner()
}

pub type M3 = Matrix3<f64>;
pub type V3 = Vector3<f64>;

/// SplitMix64: small, seeded, reproducible.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    pub fn gauss(&mut self) -> f64 {
        let u1 = self.unit().max(1e-300);
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
    pub fn unit_vector(&mut self) -> V3 {
        loop {
            let v = V3::new(self.gauss(), self.gauss(), self.gauss());
            if v.norm() > 1e-3 {
                return v.normalize();
            }
        }
    }
}

/// The class of camera displacement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Class {
    Rotation,
    Translation,
    General,
}

/// q(t) = 3t² − 2t³, written out again here so that the truth does not borrow it.
pub fn q_of(t: f64) -> f64 {
    3.0 * t * t - 2.0 * t * t * t
}

/// A two-view scene with its optimal path.
#[derive(Debug, Clone)]
pub struct Scene {
    pub k: M3,
    pub normal: V3,
    pub distance: f64,
    /// Rotation vector of R0.
    pub r0: V3,
    /// b0 (not divided by d*).
    pub b0: V3,
    pub width: f64,
    pub height: f64,
}

impl Scene {
    /// A random scene of the class, with both cameras in front of the plane.
    pub fn random(rng: &mut Rng, class: Class) -> Self {
        loop {
            let fx = rng.range(500.0, 1200.0);
            let fy = fx * rng.range(0.9, 1.1);
            let (width, height) = (
                rng.range(600.0, 1400.0).round(),
                rng.range(400.0, 1000.0).round(),
            );
            let k = M3::new(
                fx,
                rng.range(-2.0, 2.0),
                width / 2.0 + rng.range(-20.0, 20.0),
                0.0,
                fy,
                height / 2.0 + rng.range(-20.0, 20.0),
                0.0,
                0.0,
                1.0,
            );
            let mut normal = rng.unit_vector();
            if normal.z < 0.0 {
                normal = -normal;
            }
            if normal.z < 0.5 {
                continue;
            }
            let distance = rng.range(0.5, 3.0);
            let r0 = match class {
                Class::Translation => V3::zeros(),
                _ => rng.unit_vector() * rng.range(0.05, 2.8),
            };
            let b0 = match class {
                Class::Rotation => V3::zeros(),
                _ => rng.unit_vector() * distance * rng.range(0.1, 0.8),
            };
            let s = Self {
                k,
                normal,
                distance,
                r0,
                b0,
                width,
                height,
            };
            // Both cameras (and every camera of the path) on the front side of the plane.
            let ok = (0..=20).all(|i| {
                let t = i as f64 / 20.0;
                let (r, b) = (s.rotation_at(t), s.translation_at(t));
                let centre = -(r.transpose() * b);
                s.distance - s.normal.dot(&centre) > 0.2 * s.distance
            });
            if ok {
                return s;
            }
        }
    }

    /// A random scene of the class whose target (the plane around the desired image's
    /// centre) is in front of every camera of the path and inside the initial image.
    pub fn visible(rng: &mut Rng, class: Class) -> Self {
        loop {
            let mut s = Self::random(rng, class);
            if class != Class::Translation {
                s.r0 = s.r0.normalize() * rng.range(0.05, 1.0);
            }
            let k_inv = s.k_inv();
            let ok = [
                (0.25, 0.25),
                (0.75, 0.25),
                (0.5, 0.5),
                (0.25, 0.75),
                (0.75, 0.75),
            ]
            .iter()
            .all(|&(u, v)| {
                let ray = k_inv * V3::new(u * s.width, v * s.height, 1.0);
                let x = ray * (s.distance / s.normal.dot(&ray));
                let front = (0..=20).all(|i| {
                    let t = i as f64 / 20.0;
                    (s.rotation_at(t) * x + s.translation_at(t)).z > 0.1 * s.distance
                });
                let [px, py] = s.project(&x, 0.0);
                front
                    && px > -0.5 * s.width
                    && px < 1.5 * s.width
                    && py > -0.5 * s.height
                    && py < 1.5 * s.height
            });
            if ok {
                return s;
            }
        }
    }

    pub fn k_inv(&self) -> M3 {
        self.k.try_inverse().expect("K is invertible")
    }

    /// R(t) = R0 exp(q log R0ᵀ) = exp((1 − q) r0).
    pub fn rotation_at(&self, t: f64) -> M3 {
        exp_so3(&(self.r0 * (1.0 - q_of(t))))
    }

    /// b(t) = (1 − q) b0.
    pub fn translation_at(&self, t: f64) -> V3 {
        self.b0 * (1.0 - q_of(t))
    }

    /// The true G(t) = K (R(t) + b(t) n*ᵀ/d*) K⁻¹ (so G(1) = I).
    pub fn collineation_at(&self, t: f64) -> M3 {
        let h =
            self.rotation_at(t) + self.translation_at(t) * self.normal.transpose() / self.distance;
        self.k * h * self.k_inv()
    }

    /// dG/dt by a central difference of the truth.
    pub fn collineation_rate(&self, t: f64) -> M3 {
        derivative(|t| self.collineation_at(t), t)
    }

    /// The true epipole in the initial image in the scale of G(0): K b0/d*.
    pub fn epipole(&self) -> V3 {
        self.k * self.b0 / self.distance
    }

    /// Points X* in F*: `on_plane` of them on Π, the others off it by up to ±30 % depth,
    /// all visible in the desired image and in front of every camera of the path.
    pub fn points(&self, rng: &mut Rng, on_plane: usize, off_plane: usize) -> Vec<V3> {
        let mut out = Vec::with_capacity(on_plane + off_plane);
        let k_inv = self.k_inv();
        let mut attempts = 0;
        while out.len() < on_plane + off_plane {
            attempts += 1;
            assert!(
                attempts < 100_000,
                "no visible points in this scene: use Scene::visible"
            );
            let px = V3::new(
                rng.range(0.1, 0.9) * self.width,
                rng.range(0.1, 0.9) * self.height,
                1.0,
            );
            let ray = k_inv * px;
            let nm = self.normal.dot(&ray);
            if nm <= 0.05 {
                continue;
            }
            let mut depth = self.distance / nm;
            if out.len() >= on_plane {
                depth *= rng.range(0.7, 1.3);
            }
            let x = ray * depth;
            let visible = (0..=20).all(|i| {
                let t = i as f64 / 20.0;
                (self.rotation_at(t) * x + self.translation_at(t)).z > 0.05 * self.distance
            });
            if visible {
                out.push(x);
            }
        }
        out
    }

    /// The pixel projection of X* seen from the planned camera at t.
    pub fn project(&self, x: &V3, t: f64) -> [f64; 2] {
        let p = self.k * (self.rotation_at(t) * x + self.translation_at(t));
        [p.x / p.z, p.y / p.z]
    }

    /// The velocity of the projection, by central difference of the truth.
    pub fn project_rate(&self, x: &V3, t: f64) -> [f64; 2] {
        let d = derivative(
            |t| {
                let p = self.project(x, t);
                V3::new(p[0], p[1], 0.0)
            },
            t,
        );
        [d.x, d.y]
    }

    /// The physical β e0 of a point: (d* − n*ᵀX*)/Z* · K b0/d*.
    pub fn beta_epipole(&self, x: &V3) -> V3 {
        self.epipole() * ((self.distance - self.normal.dot(x)) / x.z)
    }

    /// Rotation matrix R0.
    pub fn r0_matrix(&self) -> M3 {
        exp_so3(&self.r0)
    }
}

/// d/dt by a second-order difference: central inside [0, 1], one-sided at the ends.
pub fn derivative<T>(f: impl Fn(f64) -> T, t: f64) -> T
where
    T: std::ops::Sub<Output = T> + std::ops::Add<Output = T> + std::ops::Mul<f64, Output = T>,
{
    let h = 1e-5;
    if t - h < 0.0 {
        (f(t + h) * 4.0 - f(t) * 3.0 - f(t + 2.0 * h)) * (0.5 / h)
    } else if t + h > 1.0 {
        (f(t) * 3.0 - f(t - h) * 4.0 + f(t - 2.0 * h)) * (0.5 / h)
    } else {
        (f(t + h) - f(t - h)) * (0.5 / h)
    }
}

/// Relative Frobenius distance.
pub fn rel(a: &M3, b: &M3) -> f64 {
    (a - b).norm() / b.norm()
}

/// A matched-point view of a scene: x0ᵢ (initial image) and x*ᵢ (desired image).
pub fn matches(
    scene: &Scene,
    points: &[V3],
) -> (Vec<nalgebra::Vector2<f64>>, Vec<nalgebra::Vector2<f64>>) {
    let initial = points
        .iter()
        .map(|x| scene.project(x, 0.0).into())
        .collect();
    let desired = points
        .iter()
        .map(|x| scene.project(x, 1.0).into())
        .collect();
    (initial, desired)
}

/// Unit normal and distance of the plane through three points of F*.
pub fn plane_through(a: &V3, b: &V3, c: &V3) -> (V3, f64) {
    let mut n = (b - a).cross(&(c - a)).normalize();
    let mut d = n.dot(a);
    if d < 0.0 {
        n = -n;
        d = -d;
    }
    (n, d)
}

/// A scene whose optimal path leaves the image between two images that keep `margin`: the initial camera on an orbit about the target (a rotation of 0.9–1.3 rad
/// about an axis in the image plane, with the translation that keeps the target ahead),
/// the target spread over the desired image, its plane facing both cameras.
pub fn leaving_view(rng: &mut Rng, margin: f64, points: usize, coplanar: bool) -> (Scene, Vec<V3>) {
    loop {
        let mut scene = Scene::visible(rng, Class::General);
        let a = rng.range(0.0, std::f64::consts::TAU);
        let axis = V3::new(a.cos(), a.sin(), 0.0);
        let angle = rng.range(0.9, 1.3);
        scene.r0 = axis * angle;
        let r0 = exp_so3(&scene.r0);
        let target = V3::new(0.0, 0.0, rng.range(1.0, 3.0));
        scene.b0 = target - r0 * target;
        // The plane through the target, facing halfway between the two optical axes.
        let initial_axis = r0.transpose() * V3::z();
        // Not exactly halfway: the symmetric plane makes G0 a homology, which a pure
        // translation explains as well.
        let tilt = V3::new(rng.range(-0.2, 0.2), rng.range(-0.2, 0.2), 0.0);
        scene.normal = (V3::z() + initial_axis + tilt).normalize();
        scene.distance = scene.normal.dot(&target);
        let k_inv = scene.k_inv();
        let inside = |p: [f64; 2], by: f64| {
            p[0] > by && p[0] < scene.width - by && p[1] > by && p[1] < scene.height - by
        };
        let mut xs = Vec::with_capacity(points);
        for i in 0..points {
            let px = V3::new(
                rng.range(0.1, 0.9) * scene.width,
                rng.range(0.1, 0.9) * scene.height,
                1.0,
            );
            let ray = k_inv * px;
            let depth = scene.distance / scene.normal.dot(&ray);
            let off = if coplanar || i < 4 {
                1.0
            } else {
                rng.range(0.85, 1.15)
            };
            xs.push(ray * depth * off);
        }
        let ok = scene.distance > 0.0
            && xs.iter().all(|x| {
                x.z > 0.0
                    && inside(scene.project(x, 0.0), margin + 1.0)
                    && (0..=100).all(|i| {
                        let t = i as f64 / 100.0;
                        (scene.rotation_at(t) * x + scene.translation_at(t)).z > 0.2 * x.z
                    })
            });
        // Out of the image itself, not only of the margin, somewhere on the way.
        let leaves = ok
            && xs
                .iter()
                .any(|x| (0..=400).any(|i| !inside(scene.project(x, i as f64 / 400.0), 0.0)));
        if leaves {
            return (scene, xs);
        }
    }
}
