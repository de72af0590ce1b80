//! Materials: each world material name maps to one gray texture in `assets/textures/` (made by
//! `cargo run --example make_textures`, embedded in the binary) and the size in metres one tile of
//! it covers.

use crate::world::MATERIALS;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
/// A surface material of the rendered world: one gray texture each (a layer of the texture array),
/// with its tile size.
pub enum Material {
    /// Bare concrete floor.
    FloorConcrete,
    /// Epoxy-coated floor.
    FloorEpoxy,
    /// Painted wall.
    WallPaint,
    /// Brick wall.
    WallBrick,
    /// Pallet racking.
    Racking,
    /// Pallet wood.
    PalletWood,
    /// Cardboard boxes.
    Cardboard,
    /// Concrete (columns).
    Concrete,
    /// Bare metal.
    Metal,
    /// Plastic crates.
    PlasticCrate,
    /// The bar-code stripes of a localiser target.
    Barcode,
    /// Flat paint without texture (truth scenes).
    MatteLight,
    /// Flat dark paint without texture (truth scenes).
    MatteDark,
}

/// Every material, in texture-layer order (the order of `world::MATERIALS`).
pub const ALL: [Material; 13] = [
    Material::FloorConcrete,
    Material::FloorEpoxy,
    Material::WallPaint,
    Material::WallBrick,
    Material::Racking,
    Material::PalletWood,
    Material::Cardboard,
    Material::Concrete,
    Material::Metal,
    Material::PlasticCrate,
    Material::Barcode,
    Material::MatteLight,
    Material::MatteDark,
];

/// Side of every texture, pixels.
pub const TEXTURE_SIZE: u32 = 256;

impl Material {
    /// The material's name in world files.
    pub fn name(self) -> &'static str {
        MATERIALS[self.layer() as usize]
    }

    /// World validation guarantees the name; an unknown one falls back to painted wall.
    pub fn from_name(name: &str) -> Material {
        ALL.iter()
            .copied()
            .find(|m| m.name() == name)
            .unwrap_or(Material::WallPaint)
    }

    /// Index of the material's layer in the texture array.
    pub fn layer(self) -> u32 {
        ALL.iter().position(|m| *m == self).unwrap_or(0) as u32
    }

    /// Metres covered by one tile of the texture.
    pub fn tile_metres(self) -> f64 {
        match self {
            Material::FloorConcrete | Material::FloorEpoxy => 4.0,
            Material::WallPaint => 3.0,
            Material::WallBrick => 2.0,
            Material::Racking => 2.5,
            Material::PalletWood => 1.2,
            Material::Cardboard => 1.0,
            Material::Concrete => 2.0,
            Material::Metal => 1.0,
            Material::PlasticCrate => 0.6,
            Material::Barcode => 0.3,
            Material::MatteLight | Material::MatteDark => 1.0,
        }
    }

    /// The material's texture, PNG-encoded (embedded in the binary).
    pub fn png(self) -> &'static [u8] {
        match self {
            Material::FloorConcrete => include_bytes!("../../assets/textures/floor_concrete.png"),
            Material::FloorEpoxy => include_bytes!("../../assets/textures/floor_epoxy.png"),
            Material::WallPaint => include_bytes!("../../assets/textures/wall_paint.png"),
            Material::WallBrick => include_bytes!("../../assets/textures/wall_brick.png"),
            Material::Racking => include_bytes!("../../assets/textures/racking.png"),
            Material::PalletWood => include_bytes!("../../assets/textures/pallet_wood.png"),
            Material::Cardboard => include_bytes!("../../assets/textures/cardboard.png"),
            Material::Concrete => include_bytes!("../../assets/textures/concrete.png"),
            Material::Metal => include_bytes!("../../assets/textures/metal.png"),
            Material::PlasticCrate => include_bytes!("../../assets/textures/plastic_crate.png"),
            Material::Barcode => include_bytes!("../../assets/textures/barcode.png"),
            Material::MatteLight => include_bytes!("../../assets/textures/matte_light.png"),
            Material::MatteDark => include_bytes!("../../assets/textures/matte_dark.png"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_world_material_has_a_texture() {
        assert_eq!(ALL.len(), MATERIALS.len());
        for m in ALL {
            assert_eq!(Material::from_name(m.name()), m);
        }
    }
}
