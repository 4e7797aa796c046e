//! The bus behind the driver. Both interfaces implement [`Interface`], so the
//! driver is generic over one small trait and the SPI- and I2C-only details
//! (read bit, auto-increment bit, slave address) live here alone.

use embedded_hal::i2c::I2c;
use embedded_hal::spi::{Operation, SpiDevice};

/// Register access to the chip: single writes and reads, and burst reads with
/// the address auto-incremented by the chip.
pub trait Interface {
    type Error;

    fn write_register(&mut self, reg: u8, value: u8) -> Result<(), Self::Error>;
    fn read_register(&mut self, reg: u8) -> Result<u8, Self::Error>;
    /// Reads `buf.len()` bytes starting at `start`, auto-incrementing. With
    /// the FIFO enabled the chip wraps the address from OUT_Z_H (0x2D) back
    /// to OUT_X_L (0x28), so a burst from 0x28 drains consecutive FIFO slots.
    fn read_registers(&mut self, start: u8, buf: &mut [u8]) -> Result<(), Self::Error>;
}

/// SPI (mode 3, 4-wire). Each access is one `SpiDevice::transaction` (one
/// chip-select assertion). A register write is a single
/// `Operation::Write(&[address, value])`; a read is
/// `Operation::Write(&[address])` followed by `Operation::Read(buf)`. The
/// address byte carries the register in bits 5:0, bit 7 = read (RW), bit 6 =
/// auto-increment (MS), set only on burst reads.
#[derive(Debug)]
pub struct SpiInterface<SPI> {
    spi: SPI,
}

impl<SPI> SpiInterface<SPI> {
    /// Bit 7 of the address byte: read.
    pub const READ: u8 = 0x80;
    /// Bit 6 of the address byte: auto-increment the address (MS).
    pub const AUTO_INCREMENT: u8 = 0x40;
    const ADDR_MASK: u8 = 0x3F;

    pub fn new(spi: SPI) -> Self {
        SpiInterface { spi }
    }

    pub fn release(self) -> SPI {
        self.spi
    }
}

impl<SPI: SpiDevice> Interface for SpiInterface<SPI> {
    type Error = SPI::Error;

    fn write_register(&mut self, reg: u8, value: u8) -> Result<(), Self::Error> {
        self.spi
            .transaction(&mut [Operation::Write(&[reg & Self::ADDR_MASK, value])])
    }

    fn read_register(&mut self, reg: u8) -> Result<u8, Self::Error> {
        let mut b = [0u8];
        self.spi.transaction(&mut [
            Operation::Write(&[Self::READ | (reg & Self::ADDR_MASK)]),
            Operation::Read(&mut b),
        ])?;
        Ok(b[0])
    }

    fn read_registers(&mut self, start: u8, buf: &mut [u8]) -> Result<(), Self::Error> {
        self.spi.transaction(&mut [
            Operation::Write(&[Self::READ | Self::AUTO_INCREMENT | (start & Self::ADDR_MASK)]),
            Operation::Read(buf),
        ])
    }
}

/// The 7-bit I2C slave address, set by the SDO/SA0 pin.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SlaveAddr {
    /// 0x6B: SDO/SA0 tied high (most breakout boards).
    #[default]
    Default,
    /// 0x6A: SDO/SA0 tied low.
    Alternative,
    /// Any other address (the L3G4200D uses 0x68/0x69).
    Raw(u8),
}

impl SlaveAddr {
    pub fn addr(self) -> u8 {
        match self {
            SlaveAddr::Default => 0x6B,
            SlaveAddr::Alternative => 0x6A,
            SlaveAddr::Raw(a) => a,
        }
    }
}

impl From<u8> for SlaveAddr {
    fn from(a: u8) -> Self {
        match a {
            0x6B => SlaveAddr::Default,
            0x6A => SlaveAddr::Alternative,
            other => SlaveAddr::Raw(other),
        }
    }
}

/// I2C. Writes are `write(addr, [sub, value])`; reads are
/// `write_read(addr, [sub], buf)` with a repeated start; bit 7 of the
/// sub-address asks for auto-increment and is set only on burst reads.
#[derive(Debug)]
pub struct I2cInterface<I2C> {
    i2c: I2C,
    addr: u8,
}

impl<I2C> I2cInterface<I2C> {
    /// Bit 7 of the sub-address: auto-increment.
    pub const AUTO_INCREMENT: u8 = 0x80;

    pub fn new(i2c: I2C, addr: SlaveAddr) -> Self {
        I2cInterface {
            i2c,
            addr: addr.addr(),
        }
    }

    pub fn address(&self) -> u8 {
        self.addr
    }

    pub fn release(self) -> I2C {
        self.i2c
    }
}

impl<I2C: I2c> Interface for I2cInterface<I2C> {
    type Error = I2C::Error;

    fn write_register(&mut self, reg: u8, value: u8) -> Result<(), Self::Error> {
        self.i2c.write(self.addr, &[reg & 0x7F, value])
    }

    fn read_register(&mut self, reg: u8) -> Result<u8, Self::Error> {
        let mut b = [0u8];
        self.i2c.write_read(self.addr, &[reg & 0x7F], &mut b)?;
        Ok(b[0])
    }

    fn read_registers(&mut self, start: u8, buf: &mut [u8]) -> Result<(), Self::Error> {
        self.i2c
            .write_read(self.addr, &[Self::AUTO_INCREMENT | (start & 0x7F)], buf)
    }
}

/// Any `&mut` interface is an interface, so a caller can lend the driver a
/// bus it keeps.
impl<T: Interface + ?Sized> Interface for &mut T {
    type Error = T::Error;

    fn write_register(&mut self, reg: u8, value: u8) -> Result<(), Self::Error> {
        (**self).write_register(reg, value)
    }
    fn read_register(&mut self, reg: u8) -> Result<u8, Self::Error> {
        (**self).read_register(reg)
    }
    fn read_registers(&mut self, start: u8, buf: &mut [u8]) -> Result<(), Self::Error> {
        (**self).read_registers(start, buf)
    }
}
