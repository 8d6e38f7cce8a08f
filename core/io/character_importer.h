// The assimp importer exactly as LoadCharacter configures it (internal to core/io): code that
// re-reads a character file to edit its scene (skinned_export.cc) must see the same meshes,
// in the same order, with the same vertices as MeshSource describes.
#pragma once

namespace Assimp {
class Importer;
}

namespace rigless::internal {

// Keeps only the character readers and sets the properties LoadCharacter uses.
void ConfigureCharacterImporter(Assimp::Importer& importer);

// The post-processing flags LoadCharacter reads with.
unsigned CharacterImportFlags();

}  // namespace rigless::internal
